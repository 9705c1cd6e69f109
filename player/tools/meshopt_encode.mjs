// EXT_meshopt_compression streams for `skingim export --compress draco`, by meshoptimizer's own encoder
// (npm meshoptimizer, MeshoptEncoder: its filters, then encodeGltfBuffer, bitstream version 0 as the
// extension fixes).
// Usage: node player/tools/meshopt_encode.mjs JOBS.json IN.bin OUT.bin
// JOBS.json: [{offset, count, stride, mode, filter, bits, expMode}, ...], one per stream of IN.bin:
//   filter "NONE": IN holds the stream's count * stride bytes as they are stored;
//   "QUATERNION" / "EXPONENTIAL": IN holds count * (stride / 2 or / 4) float32 values (x y z w
//   quaternions; vectors), filtered here to count * stride bytes (encodeFilterQuat / encodeFilterExp).
// OUT.bin: the compressed streams one after another, each padded to 4 bytes. stdout: one JSON line
// {streams: [{byteOffset, byteLength}]} (offsets into OUT.bin).
import fs from 'node:fs';
import { MeshoptEncoder } from 'meshoptimizer/encoder';

const [jobsPath, inPath, outPath] = process.argv.slice(2);
const LEVEL = 3; // encodeVertexBufferLevel's highest level
const jobs = JSON.parse(fs.readFileSync(jobsPath, 'utf8'));
const input = fs.readFileSync(inPath);
await MeshoptEncoder.ready;

const parts = [];
const streams = [];
let offset = 0;
for (const job of jobs) {
  const { count, stride, mode, filter, bits } = job;
  let bytes;
  if (filter === 'NONE') {
    bytes = new Uint8Array(input.buffer, input.byteOffset + job.offset, count * stride);
  } else {
    const floats = filter === 'QUATERNION' ? count * 4 : (count * stride) / 4;
    const src = new Float32Array(input.buffer.slice(input.byteOffset + job.offset,
      input.byteOffset + job.offset + floats * 4));
    bytes = filter === 'QUATERNION'
      ? MeshoptEncoder.encodeFilterQuat(src, count, stride, bits)
      : MeshoptEncoder.encodeFilterExp(src, count, stride, bits, job.expMode || 'SharedVector');
  }
  const packed = mode === 'ATTRIBUTES'
    ? MeshoptEncoder.encodeVertexBufferLevel(bytes, count, stride, LEVEL, 0)
    : MeshoptEncoder.encodeGltfBuffer(bytes, count, stride, mode, 0);
  const pad = (4 - (packed.length % 4)) % 4;
  streams.push({ byteOffset: offset, byteLength: packed.length });
  parts.push(packed, new Uint8Array(pad));
  offset += packed.length + pad;
}
fs.writeFileSync(outPath, Buffer.concat(parts.map((p) => Buffer.from(p.buffer, p.byteOffset, p.length))));
console.log(JSON.stringify({ streams }));
