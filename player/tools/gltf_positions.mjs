// Vertex positions of a glTF/GLB export as three.js computes them (skinning + morph targets), in Node.
// Usage: node player/tools/gltf_positions.mjs IN.glb OUT.f32 [first:stop]
// Writes float32 (frames, n, 3) little-endian to OUT.f32 and one JSON line {vertices, frames, times}
// on stdout. EXT_meshopt_compression is decoded by three's own MeshoptDecoder, KHR_draco_mesh_compression
// by the player's Draco decoder (src/three/dracoAdapter.js: three's DRACOLoader needs Web Workers). Textures are not
// decoded (Node has no image decoder; positions do not depend on them): each is an empty texture.
// With several primitives (one per material) the positions of every skinned mesh are concatenated,
// each vertex set once (primitives that share their accessors share one position attribute).
import fs from 'node:fs';
import * as THREE from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { MeshoptDecoder } from 'three/examples/jsm/libs/meshopt_decoder.module.js';
import { framePositions } from '../src/three/gltfPositions.js';
import { dracoAdapter } from '../src/three/dracoAdapter.js';

const [input, output, range] = process.argv.slice(2);
const data = fs.readFileSync(input);
const buf = data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength);
const loader = new GLTFLoader();
loader.setMeshoptDecoder(MeshoptDecoder);
loader.setDRACOLoader(dracoAdapter);
loader.register(() => ({ name: 'skingim_no_images', loadTexture: () => Promise.resolve(new THREE.Texture()) }));
await MeshoptDecoder.ready;
loader.parse(buf, '', (gltf) => {
  let frames;
  if (range) {
    const [a, b] = range.split(':').map(Number);
    frames = Array.from({ length: b - a }, (_, i) => a + i);
  }
  const r = allPositions(gltf, frames);
  fs.writeFileSync(output, Buffer.from(r.positions.buffer));
  console.log(JSON.stringify({ vertices: r.vertices, frames: r.frames.length, times: r.times }));
}, (err) => { console.error(String(err && err.message || err)); process.exit(1); });

/** framePositions of every distinct skinned mesh (one per vertex set), concatenated per frame. */
function allPositions(gltf, frames) {
  const meshes = [];
  const seen = new Set();
  gltf.scene.traverse((o) => {
    if (o.isSkinnedMesh && !seen.has(o.geometry.attributes.position)) {
      seen.add(o.geometry.attributes.position);
      meshes.push(o);
    }
  });
  if (meshes.length <= 1) return framePositions(gltf, frames);
  const parts = meshes.map((m) => {
    // framePositions takes the first skinned mesh of a scene: hand it each in turn
    const others = meshes.filter((o) => o !== m);
    others.forEach((o) => { o.isSkinnedMesh = false; o.isMesh = false; });
    const r = framePositions(gltf, frames);
    others.forEach((o) => { o.isSkinnedMesh = true; o.isMesh = true; });
    return r;
  });
  const k = parts[0].frames.length;
  const n = parts.reduce((a, r) => a + r.vertices, 0);
  const out = new Float32Array(k * n * 3);
  for (let f = 0; f < k; f++) {
    let off = 0;
    for (const r of parts) {
      out.set(r.positions.subarray(f * r.vertices * 3, (f + 1) * r.vertices * 3), (f * n + off) * 3);
      off += r.vertices;
    }
  }
  return { positions: out, vertices: n, frames: parts[0].frames, times: parts[0].times };
}
