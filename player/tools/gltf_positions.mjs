// Vertex positions of a glTF/GLB export as three.js computes them (skinning + morph targets), in Node.
// Usage: node player/tools/gltf_positions.mjs IN.glb OUT.f32 [first:stop]
// Writes float32 (frames, n, 3) little-endian to OUT.f32 and one JSON line {vertices, frames, times}
// on stdout. EXT_meshopt_compression is decoded by three's own MeshoptDecoder.
import fs from 'node:fs';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { MeshoptDecoder } from 'three/examples/jsm/libs/meshopt_decoder.module.js';
import { framePositions } from '../src/three/gltfPositions.js';

const [input, output, range] = process.argv.slice(2);
const data = fs.readFileSync(input);
const buf = data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength);
const loader = new GLTFLoader();
loader.setMeshoptDecoder(MeshoptDecoder);
await MeshoptDecoder.ready;
loader.parse(buf, '', (gltf) => {
  let frames;
  if (range) {
    const [a, b] = range.split(':').map(Number);
    frames = Array.from({ length: b - a }, (_, i) => a + i);
  }
  const r = framePositions(gltf, frames);
  fs.writeFileSync(output, Buffer.from(r.positions.buffer));
  console.log(JSON.stringify({ vertices: r.vertices, frames: r.frames.length, times: r.times }));
}, (err) => { console.error(String(err && err.message || err)); process.exit(1); });
