// The rest package and the stream members of skingim/decoder.py, in JavaScript: the "pred-lzma"
// textures (mcgim, cor), the valid mask, the seam table, the geometry image's own faces
// (GeometryImage.faces) and the closed-loop corrections (FixStream). Array layouts follow the
// Python functions of the same names; everything is decoded once, at load time.

import { fromBytePlanesZigzag, unxz, view } from './bytes.js';
import { FormatError } from './errors.js';

export const FORMAT = 'skingim.sgim';
export const FORMAT_VERSION = 3;

/** manifest lookup that names the missing key (decoder._get). */
export function get(m, ...keys) {
  let cur = m;
  for (const k of keys) {
    if (cur === null || typeof cur !== 'object' || !(k in cur)) throw new FormatError(`manifest lacks ${keys.join('.')}`);
    cur = cur[k];
  }
  return cur;
}

/** decode_mask: lzma packed bits (MSB first) -> Uint8Array h*w of 0/1. */
export async function decodeMask(data, h, w) {
  const bits = await unxz(data, 'valid mask');
  if (bits.length !== Math.ceil((h * w) / 8)) throw new FormatError('valid mask has the wrong size');
  const out = new Uint8Array(h * w);
  for (let i = 0; i < h * w; i++) out[i] = (bits[i >> 3] >> (7 - (i & 7))) & 1;
  return out;
}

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

/** _planes_lzma_decode: (cols planes of rows values) -> Array of cols typed arrays. */
export async function planesLzmaDecode(data, bits, rows, cols, what) {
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

/**
 * read_rest_package: the geometry image (16-bit positions, valid texels, seam table) and the
 * skinning maps and centers, all in image layout (W x H), ready to upload as textures.
 */
export async function readRestPackage(members, m) {
  const main = get(m, 'gim');
  const rp = get(m, 'rest');
  const H = +main.height, W = +main.width;
  const cr = +main.chart_rows, seamRow = +main.seam_row, nSeam = +main.n_seam;
  if (!(cr > 0 && cr < seamRow && seamRow <= H && seamRow * W + nSeam <= H * W)) {
    throw new FormatError('geometry image layout is inconsistent');
  }
  const need = (name) => {
    const d = members.get(name);
    if (!d) throw new FormatError(`member ${name} is missing`);
    return d;
  };
  const vc = await decodeMask(need('mask'), cr, W);
  const bits = +rp.position_bits;
  const pos = await decodeTexture(need('mcgim'), vc, cr, W, nSeam, 3, 'mcgim texture');
  const valid = new Uint8Array(H * W);
  valid.set(vc);
  for (let i = 0; i < nSeam; i++) valid[seamRow * W + i] = 1;
  const Q = new Uint16Array(H * W * 4); // RGBA16UI: 16-bit positions, alpha = valid
  for (let t = 0; t < cr * W; t++) {
    if (!valid[t]) continue;
    for (let c = 0; c < 3; c++) Q[4 * t + c] = requantize16(pos.chart[3 * t + c], bits);
    Q[4 * t + 3] = 65535;
  }
  for (let i = 0; i < nSeam; i++) {
    const t = seamRow * W + i;
    for (let c = 0; c < 3; c++) Q[4 * t + c] = requantize16(pos.seam[3 * i + c], bits);
    Q[4 * t + 3] = 65535;
  }
  const lin = [];
  for (let t = 0; t < H * W; t++) if (valid[t]) lin.push(t);
  const nv = lin.length;
  // seam table
  const hasSeam = get(m, 'members').includes('seam');
  let strip = new Int32Array(0), excluded = new Int32Array(0);
  if (hasSeam) {
    const nStrip = +rp.strip_triangles, nExc = +rp.excluded_cells;
    const raw = await unxz(need('seam'), 'seam table');
    if (raw.length !== 4 * (3 * nStrip + nExc)) throw new FormatError('seam table has the wrong size');
    const a = new Int32Array(raw.buffer, raw.byteOffset, raw.length / 4);
    strip = new Int32Array(3 * nStrip);
    let first = 0;
    for (let i = 0; i < nStrip; i++) {
      first += a[i];
      strip[3 * i] = first;
      strip[3 * i + 1] = first + a[nStrip + i];
      strip[3 * i + 2] = first + a[2 * nStrip + i];
    }
    for (const t of strip) if (t < 0 || t >= H * W || !valid[t]) throw new FormatError('seam table refers to texels that are not valid');
    excluded = new Int32Array(nExc);
    let acc = 0;
    for (let i = 0; i < nExc; i++) excluded[i] = acc += a[3 * nStrip + i];
  }
  const mb = +get(m, 'skinning', 'map_bits');
  if (mb !== 8 && mb !== 16) throw new FormatError(`skinning map bit depth ${mb}`);
  const ism = await planesLzmaDecode(need('ism'), mb, nv, 3, 'index skinning map');
  const wsm = await planesLzmaDecode(need('wsm'), mb, nv, 3, 'weight skinning map');
  const toImage = (planes) => {
    const img = new Uint16Array(H * W * 4);
    for (let i = 0; i < nv; i++) for (let c = 0; c < 3; c++) img[4 * lin[i] + c] = planes[c][i];
    return img;
  };
  let cor = null;
  if (members.has('cor')) {
    const ct = await decodeTexture(members.get('cor'), vc, cr, W, nSeam, 3, 'centers-of-rotation texture');
    cor = new Uint16Array(H * W * 4);
    for (let t = 0; t < cr * W; t++) for (let c = 0; c < 3; c++) cor[4 * t + c] = ct.chart[3 * t + c];
    for (let i = 0; i < nSeam; i++) for (let c = 0; c < 3; c++) cor[4 * (seamRow * W + i) + c] = ct.seam[3 * i + c];
  }
  const offset = get(m, 'model', 'offset').map(Number);
  const size = [].concat(get(m, 'model', 'size')).map(Number);
  while (size.length < 3) size.push(size[0]);
  return {
    W, H, cr, valid, lin: Int32Array.from(lin), Q, strip, excluded, offset, size,
    ismPlanes: ism, wsmPlanes: wsm, ism: toImage(ism), wsm: toImage(wsm), cor, mapBits: mb,
  };
}

/** GeometryImage.faces: the reconstruction's triangles over vertex ids (texel order). */
export function gimFaces(g) {
  const { W, H, cr, valid, Q, offset, size, strip, excluded } = g;
  const vid = new Int32Array(W * H).fill(-1);
  g.lin.forEach((t, i) => { vid[t] = i; });
  const ex = new Set(excluded);
  const P = (t, c) => (Q[4 * t + c] / 65535) * size[c] + offset[c];
  const d2 = (s, t) => {
    let s2 = 0;
    for (let c = 0; c < 3; c++) { const d = P(s, c) - P(t, c); s2 += d * d; }
    return s2;
  };
  const t1 = [], t2 = [];
  for (let y = 0; y < cr - 1; y++) {
    for (let x = 0; x < W - 1; x++) {
      const a = y * W + x;
      if (!(valid[a] && valid[a + 1] && valid[a + W] && valid[a + W + 1]) || ex.has(a)) continue;
      const b = a + 1, c = a + W + 1, d = a + W;
      if (Math.sqrt(d2(a, c)) <= Math.sqrt(d2(b, d))) { t1.push(a, b, c); t2.push(a, c, d); }
      else { t1.push(a, b, d); t2.push(b, c, d); }
    }
  }
  const all = t1.concat(t2, Array.from(strip));
  const F = new Uint32Array(all.length);
  for (let i = 0; i < all.length; i++) F[i] = vid[all[i]];
  return F;
}

/**
 * FixStream: the dt_fix member -> per frame {ids: Int32Array, values: Float32Array (3 per id)}.
 * The whole member is small (16 bytes per correction), so every frame is decoded at once; with
 * "previous-frame" prediction each value is relative to the same id's value in the frame before.
 */
export async function decodeFixes(data, k, nv, step, temporal) {
  const raw = await unxz(data, 'DT corrections');
  if (raw.length % 4) throw new FormatError('DT corrections have a bad size');
  const N = raw.length / 4;
  const val = (i) => {
    const z = raw[i] * 16777216 + (raw[N + i] << 16) + (raw[2 * N + i] << 8) + raw[3 * N + i];
    return z & 1 ? -((z + 1) / 2) : z / 2;
  };
  if (N < k) throw new FormatError('DT corrections are inconsistent with the frame count');
  const counts = [];
  let T = 0;
  for (let f = 0; f < k; f++) { const c = val(f); if (c < 0) throw new FormatError('DT corrections are inconsistent with the frame count'); counts.push(c); T += c; }
  if (N !== k + 4 * T) throw new FormatError('DT corrections are inconsistent with the frame count');
  const prev = temporal ? new Float64Array(3 * nv) : null;
  const has = temporal ? new Uint8Array(nv) : null;
  let last = new Int32Array(0);
  const frames = [];
  let pos = 0;
  for (const c of counts) {
    const ids = new Int32Array(c);
    const v = new Float64Array(3 * c);
    let acc = 0;
    for (let j = 0; j < c; j++) {
      acc += val(k + pos + j);
      if (acc < 0 || acc >= nv) throw new FormatError('DT corrections refer to texels outside the image');
      ids[j] = acc;
    }
    const base = k + T + pos;
    for (let a = 0; a < 3; a++) for (let j = 0; j < c; j++) v[3 * j + a] = val(base + a * T + j);
    if (temporal) {
      for (let j = 0; j < c; j++) if (has[ids[j]]) for (let a = 0; a < 3; a++) v[3 * j + a] += prev[3 * ids[j] + a];
      for (const i of last) has[i] = 0;
      for (let j = 0; j < c; j++) { has[ids[j]] = 1; for (let a = 0; a < 3; a++) prev[3 * ids[j] + a] = v[3 * j + a]; }
      last = ids;
    }
    pos += c;
    const values = new Float32Array(3 * c);
    for (let i = 0; i < 3 * c; i++) values[i] = v[i] * step;
    frames.push({ ids, values });
  }
  return frames;
}
