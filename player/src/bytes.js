// Byte-level helpers shared by the member decoders: CRC-32, xz (the container's lzma members are
// Python `lzma.compress` output, i.e. .xz streams) and the zigzag / byte-plane integer layouts of
// skingim.decoder (_unzigzag, _from_byte_planes).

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

/** Decompress one .xz stream (Uint8Array) -> Uint8Array; a corrupt stream is a FormatError. */
export async function unxz(data, what) {
  if (!xzModule) {
    await loadScript('vendor/xz-decompress.min.js');
    xzModule = globalThis['xz-decompress'];
    if (!xzModule) throw new Error('vendor/xz-decompress.min.js did not load');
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

/** zigzag-coded unsigned 32-bit value -> signed integer (skingim.decoder._unzigzag). */
export function unzigzag(z) {
  return z & 1 ? -((z + 1) / 2) : z / 2;
}

/**
 * Four byte planes (most significant first) of c channels x p elements -> c Float64Arrays of p
 * signed values (zigzag undone): skingim.decoder._from_byte_planes followed by _unzigzag.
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
