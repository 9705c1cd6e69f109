// Decode a glb that uses EXT_meshopt_compression into a plain glb (same accessors, the decoded
// bytes in place of each compressed bufferView), with meshoptimizer's own decoder, so that a
// reader without the extension (skingim's) can measure what gltfpack's file plays back.
// Usage: node meshopt_unpack.mjs IN.glb OUT.glb   (meshoptimizer from the player's node_modules)
import { readFileSync, writeFileSync } from 'node:fs';
import { createRequire } from 'node:module';

const require = createRequire(import.meta.url);
const [, , input, output, modules] = process.argv;
const { MeshoptDecoder } = await import(require.resolve('meshoptimizer', { paths: [modules] }));
await MeshoptDecoder.ready;

const glb = readFileSync(input);
const jsonLen = glb.readUInt32LE(12);
const json = JSON.parse(glb.subarray(20, 20 + jsonLen).toString('utf8'));
let bin = Buffer.alloc(0);
if (glb.length > 20 + jsonLen) {
  const binLen = glb.readUInt32LE(20 + jsonLen);
  bin = glb.subarray(28 + jsonLen, 28 + jsonLen + binLen);
}
const EXT = 'EXT_meshopt_compression';
const parts = [];
let offset = 0;
const views = json.bufferViews.map((bv) => {
  const ext = bv.extensions && bv.extensions[EXT];
  let data;
  if (ext) {
    const src = bin.subarray(ext.byteOffset || 0, (ext.byteOffset || 0) + ext.byteLength);
    data = new Uint8Array(ext.count * ext.byteStride);
    MeshoptDecoder.decodeGltfBuffer(data, ext.count, ext.byteStride, src, ext.mode, ext.filter || 'NONE');
  } else {
    data = bin.subarray(bv.byteOffset || 0, (bv.byteOffset || 0) + bv.byteLength);
  }
  const pad = (4 - (offset % 4)) % 4;
  if (pad) { parts.push(Buffer.alloc(pad)); offset += pad; }
  const out = { ...bv, buffer: 0, byteOffset: offset, byteLength: data.length };
  if (ext && ext.byteStride && ext.mode === 'ATTRIBUTES') out.byteStride = ext.byteStride;
  delete out.extensions;
  parts.push(Buffer.from(data.buffer, data.byteOffset, data.byteLength));
  offset += data.length;
  return out;
});
json.bufferViews = views;
json.buffers = [{ byteLength: offset }];
for (const key of ['extensionsUsed', 'extensionsRequired']) {
  if (json[key]) json[key] = json[key].filter((e) => e !== EXT);
}
let body = Buffer.concat(parts);
body = Buffer.concat([body, Buffer.alloc((4 - (body.length % 4)) % 4)]);
let js = Buffer.from(JSON.stringify(json), 'utf8');
js = Buffer.concat([js, Buffer.alloc((4 - (js.length % 4)) % 4, 0x20)]);
const head = Buffer.alloc(12);
head.write('glTF', 0); head.writeUInt32LE(2, 4); head.writeUInt32LE(12 + 8 + js.length + 8 + body.length, 8);
const c1 = Buffer.alloc(8); c1.writeUInt32LE(js.length, 0); c1.write('JSON', 4);
const c2 = Buffer.alloc(8); c2.writeUInt32LE(body.length, 0); c2.write('BIN\0', 4);
writeFileSync(output, Buffer.concat([head, c1, js, c2, body]));
