// The per-frame DT scales of a segment (skingim/codec/scales.py): s_k per axis, float32
// little-endian, 12 bytes a frame.

import { FormatError } from '../errors.js';

/** decode_scales -> Float32Array (3 frames). */
export function decodeScales(data, frames) {
  if (data.length !== 12 * frames) throw new FormatError(`dt_scales holds ${data.length} bytes, expected ${12 * frames}`);
  const out = new Float32Array(3 * frames);
  const dv = new DataView(data.buffer, data.byteOffset, data.byteLength);
  for (let i = 0; i < 3 * frames; i++) out[i] = dv.getFloat32(4 * i, true);
  return out;
}
