// The skinning maps of the geometry image (members ism, wsm; skingim/codec/maps.py decode_map and
// skingim/skinning/maps.py decode_ism / decode_wsm): per valid texel three channels of 8 or 16 bits,
// stored as channel planes, lzma. The ISM packs 4 bone indices of q = 3*bits/4 bits into the 3
// channels (channel 0 least significant), the WSM stores r * w_r (r = 2, 3, 4) quantized to the
// channel depth, the largest weight being 1 minus the others. The player uploads both maps as they
// are (integer textures) and unpacks them in the vertex shader (render/shaders.js `MAPS_GLSL`);
// `decodeIsm` / `decodeWsm` are the same unpacking on the CPU (the load-time checks, and the CPU
// frame loop of codec/decoder.js).

import { unxz, view } from '../bytes.js';
import { FormatError } from '../errors.js';

/** decode_map: (cols planes of rows values, 8 or 16 bits) -> Array of cols Uint16Arrays. */
export async function decodeMap(data, bits, rows, cols, what) {
  if (bits !== 8 && bits !== 16) throw new FormatError(`skinning map bit depth ${bits}`);
  const raw = await unxz(data, what);
  const size = bits === 8 ? 1 : 2;
  if (raw.length !== rows * cols * size) throw new FormatError(`${what} holds ${raw.length} bytes, expected ${rows * cols * size}`);
  const out = [];
  const dv = view(raw);
  for (let c = 0; c < cols; c++) {
    const a = new Uint16Array(rows);
    for (let i = 0; i < rows; i++) a[i] = size === 1 ? raw[c * rows + i] : dv.getUint16(2 * (c * rows + i), true);
    out.push(a);
  }
  return out;
}

/** decode_ism on channel planes -> Int32Array (n*4) of bone indices. */
export function decodeIsm(planes, bits) {
  const n = planes[0].length;
  const q = (3 * bits) / 4;
  const mask = 2 ** q - 1;
  const out = new Int32Array(4 * n);
  for (let i = 0; i < n; i++) {
    // up to 48 bits: exact in a float64
    const packed = planes[0][i] + planes[1][i] * 2 ** bits + planes[2][i] * 2 ** (2 * bits);
    for (let s = 0; s < 4; s++) out[4 * i + s] = Math.floor(packed / 2 ** (q * s)) & mask;
  }
  return out;
}

/** decode_wsm on channel planes -> Float64Array (n*4) of weights; stored weights may not sum above one. */
export function decodeWsm(planes, bits) {
  const L = 2 ** bits - 1;
  const n = planes[0].length;
  const out = new Float64Array(4 * n);
  for (let i = 0; i < n; i++) {
    const r1 = planes[0][i] / (2 * L), r2 = planes[1][i] / (3 * L), r3 = planes[2][i] / (4 * L);
    const w0 = 1 - (r1 + r2 + r3);
    if (w0 < 0) throw new FormatError(`not a ${bits}-bit weight skinning map: stored weights sum above one`);
    out[4 * i] = w0; out[4 * i + 1] = r1; out[4 * i + 2] = r2; out[4 * i + 3] = r3;
  }
  return out;
}

