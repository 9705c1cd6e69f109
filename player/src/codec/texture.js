// The "pred-lzma" textures of the geometry image (skingim/codec/texture.py): the MCGIM rest
// positions and the ORCS centers of rotation, the valid chart texels predicted from their left /
// up / up-left neighbours, the seam texels from the previous one; zigzag residuals in four byte
// planes, lzma.

import { fromBytePlanesZigzag, unxz } from '../bytes.js';
import { FormatError } from '../errors.js';

/**
 * decode_chart_texels: residuals (channel arrays of the valid texels in raster order) -> image
 * (h*w*c Float64Array, zero where invalid), undoing the left / up / up-left predictor.
 */
export function decodeChartTexels(res, valid, h, w, c) {
  const I = new Float64Array(h * w * c);
  let pos = 0;
  for (let y = 0; y < h; y++) {
    for (let x = 0; x < w; x++) {
      const t = y * w + x;
      if (!valid[t]) continue;
      const hasL = x > 0 && valid[t - 1];
      const hasU = y > 0 && valid[t - w];
      const hasUL = x > 0 && y > 0 && valid[t - w - 1];
      for (let ch = 0; ch < c; ch++) {
        const r = res[ch][pos];
        const up = hasU ? I[(t - w) * c + ch] : 0;
        let v;
        if (hasL) v = I[(t - 1) * c + ch] + r + (hasU && hasUL ? up - I[(t - w - 1) * c + ch] : 0);
        else v = r + up;
        I[t * c + ch] = v;
      }
      pos++;
    }
  }
  return I;
}

/** decode_texture: a "pred-lzma" member -> {chart: h*w*c values, seam: nSeam*c values}. */
export async function decodeTexture(data, validCharts, h, w, nSeam, channels, what) {
  const raw = await unxz(data, what);
  let p = 0;
  for (let i = 0; i < validCharts.length; i++) p += validCharts[i];
  const need = 4 * channels * (p + nSeam);
  if (raw.length !== need) throw new FormatError(`${what} holds ${raw.length} bytes, expected ${need}`);
  const res = fromBytePlanesZigzag(raw, channels, p);
  const seamRes = fromBytePlanesZigzag(raw.subarray(4 * channels * p), channels, nSeam);
  const seam = new Float64Array(nSeam * channels);
  for (let ch = 0; ch < channels; ch++) {
    let acc = 0;
    for (let i = 0; i < nSeam; i++) {
      acc += seamRes[ch][i];
      seam[i * channels + ch] = acc;
    }
  }
  return { chart: decodeChartTexels(res, validCharts, h, w, channels), seam };
}

/** requantize16: bits-bit values -> the 16-bit grid, round(q * 65535 / (2^bits - 1)). */
export function requantize16(q, bits) {
  const L = 2 ** bits - 1;
  return Math.floor((q * 65535 + Math.floor(L / 2)) / L);
}
