// Byte-level helpers shared by the member decoders: CRC-32, xz (the container's lzma members are
// Python `lzma.compress` output, i.e. .xz streams) and the zigzag / byte-plane integer layouts of
// skingim/codec/packing.py (unzigzag, from_byte_planes).

import { FormatError } from './errors.js';
import { loadScript } from './vendor.js';

const CRC_TABLE = (() => {
  const t = new Uint32Array(256);
  for (let n = 0; n < 256; n++) {
    let c = n;
    for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
    t[n] = c >>> 0;
  }
  return t;
})();

/** CRC-32 (ISO-HDLC, as zlib.crc32) of bytes. */
export function crc32(bytes, value = 0) {
  let c = (value ^ 0xffffffff) >>> 0;
  for (let i = 0; i < bytes.length; i++) c = CRC_TABLE[(c ^ bytes[i]) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

let xzModule = null;

/** Time spent in xz decompression and bytes in/out, for the page's measurements. */
export const xzStats = { ms: 0, calls: 0, bytesIn: 0, bytesOut: 0 };

/**
 * Bytes of the last .xz stream in `data` as its footer and index tell them (12-byte header, the
 * blocks padded to 4 bytes, the index, 12-byte footer), or -1 when `data` does not end in an xz
 * footer. A single stream spans the whole of `data`; a second stream, padding or garbage after it
 * does not (the decompressor would expand every concatenated stream).
 */
export function xzStreamSize(data) {
  const n = data.length;
  if (n < 24 || data[n - 2] !== 0x59 || data[n - 1] !== 0x5a) return -1;
  const index = 4 * (view(data).getUint32(n - 8, true) + 1);
  const start = n - 12 - index;
  if (start < 12 || data[start] !== 0) return -1;
  let p = start + 1;
  const end = n - 12 - 4; // the index's CRC-32
  const varint = () => {
    let v = 0, mul = 1, b;
    do {
      if (p >= end || mul > 2 ** 56) throw new FormatError('bad xz index');
      b = data[p++];
      v += (b & 0x7f) * mul;
      mul *= 128;
    } while (b & 0x80);
    return v;
  };
  let blocks = 0;
  try {
    const count = varint();
    for (let i = 0; i < count; i++) {
      blocks += 4 * Math.ceil(varint() / 4);
      varint(); // uncompressed size
    }
  } catch {
    return -1;
  }
  return 12 + blocks + index + 12;
}

/** Decompress one .xz stream (Uint8Array) -> Uint8Array; a corrupt stream, or bytes after it (a
 * second stream included), is a FormatError. */
export async function unxz(data, what) {
  const size = xzStreamSize(data);
  if (size !== data.length) {
    throw new FormatError(size < 0 ? `${what} is corrupt: it does not end in an xz stream footer (bytes after the compressed data, or cut off)`
      : `${what} is corrupt: ${data.length - size} bytes besides its xz stream (concatenated streams are refused)`);
  }
  if (!xzModule) {
    xzModule = await loadScript('vendor/xz-decompress.min.js', 'xz-decompress');
  }
  const t0 = performance.now();
  try {
    const stream = new xzModule.XzReadableStream(new Response(data).body);
    const out = new Uint8Array(await new Response(stream).arrayBuffer());
    xzStats.ms += performance.now() - t0;
    xzStats.calls++;
    xzStats.bytesIn += data.length;
    xzStats.bytesOut += out.length;
    return out;
  } catch (exc) {
    throw new FormatError(`${what} is corrupt: ${exc.message}`);
  }
}

/** zigzag-coded unsigned 32-bit value -> signed integer (skingim.codec.packing.unzigzag). */
export function unzigzag(z) {
  return z & 1 ? -((z + 1) / 2) : z / 2;
}

/**
 * Four byte planes (most significant first) of c channels x p elements -> c Float64Arrays of p
 * signed values (zigzag undone): skingim.codec.packing's byte planes followed by unzigzag.
 */
export function fromBytePlanesZigzag(raw, c, p, offset = 0) {
  const n = c * p;
  if (raw.length - offset < 4 * n) throw new FormatError(`byte planes hold ${raw.length - offset} bytes, expected ${4 * n}`);
  const out = [];
  for (let ch = 0; ch < c; ch++) {
    const a = new Float64Array(p);
    const base = offset + ch * p;
    for (let i = 0; i < p; i++) {
      const j = base + i;
      const z = raw[j] * 16777216 + (raw[n + j] << 16) + (raw[2 * n + j] << 8) + raw[3 * n + j];
      a[i] = unzigzag(z);
    }
    out.push(a);
  }
  return out;
}

/** Little-endian reader over a Uint8Array. */
export function view(bytes) {
  return new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
}
