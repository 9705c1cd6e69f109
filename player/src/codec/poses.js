// Per-frame bone poses (skingim/codec/poses.py decode_poses): "rotvec" (rotation vectors and
// translations on a `bits` grid; temporal prediction of order 1 or 2, then each bone minus its
// reference bone; zigzag residuals in 4 byte planes after the 2b uint16 references; lzma or zlib),
// "quat16" (older files: quaternions and translations, temporal differences mod 2^16 as high/low
// byte planes) and "affine32" (float32 3x4 matrices, bit patterns differenced). The result is
// packed for the GPU: per frame and bone 4 RGBA32F texels, rows [R | T] and the unit quaternion
// (w, x, y, z).

import { unxz } from '../bytes.js';
import { FormatError } from '../errors.js';

async function decompress(method, data) {
  if (method === 'lzma') return unxz(data, 'pose stream');
  if (method === 'zlib') {
    const inflate = async (bytes) => {
      const s = new Response(bytes).body.pipeThrough(new DecompressionStream('deflate'));
      return new Uint8Array(await new Response(s).arrayBuffer());
    };
    let out;
    try {
      out = await inflate(data);
    } catch (exc) {
      throw new FormatError(`pose stream is corrupt: ${exc.message}`);
    }
    // bytes after the zlib stream: not every browser refuses them, but then the stream is whole
    // without its last byte (a zlib stream needs its last byte, the Adler-32's)
    const whole = data.length > 1 && await inflate(data.subarray(0, data.length - 1)).then(() => true, () => false);
    if (whole) throw new FormatError('pose stream is corrupt: bytes after the compressed data');
    return out;
  }
  throw new FormatError(`unknown pose compression ${method}`);
}

function undeltaPlanes(raw, k, c, order) {
  if (raw.length !== 2 * k * c) throw new FormatError(`pose stream has ${raw.length} bytes, expected ${2 * k * c}`);
  const D = new Float64Array(k * c);
  for (let i = 0; i < k * c; i++) D[i] = raw[i] * 256 + raw[k * c + i];
  for (let o = 0; o < order; o++) {
    for (let f = 1; f < k; f++) for (let j = 0; j < c; j++) D[f * c + j] = (D[f * c + j] + D[(f - 1) * c + j]) % 65536;
  }
  return D;
}

/** Rotation and translation integers of a "rotvec" stream: Float64Array(k * 6b), per frame the
 * b rotation vectors then the b translations (3 each). */
function rotvecInts(raw, k, b, order) {
  const c = 6 * b, n = k * c;
  if (raw.length !== 4 * b + 4 * n) throw new FormatError(`pose stream has ${raw.length} bytes, expected ${4 * b + 4 * n}`);
  const ref = new Int32Array(2 * b);
  for (let j = 0; j < 2 * b; j++) ref[j] = raw[2 * j] + 256 * raw[2 * j + 1] - 1;
  const D = new Float64Array(n);
  const p = 4 * b;
  for (let i = 0; i < n; i++) {
    const z = ((raw[p + i] * 256 + raw[p + n + i]) * 256 + raw[p + 2 * n + i]) * 256 + raw[p + 3 * n + i];
    D[i] = z % 2 === 1 ? -(z + 1) / 2 : z / 2; // unzigzag
  }
  // references: bone j's residual plus its reference's (already added up, in depth order)
  for (let g = 0; g < 2; g++) {
    const r = ref.subarray(g * b, (g + 1) * b);
    const depth = new Int32Array(b).fill(-1);
    for (let j = 0; j < b; j++) {
      if (r[j] < -1 || r[j] >= b) throw new FormatError(`pose stream references a bone outside 0..${b - 1}`);
      if (r[j] < 0) depth[j] = 0;
    }
    const done = [];
    for (let j = 0; j < b; j++) if (depth[j] === 0) done.push(j);
    for (let level = 1; level <= b && done.length < b; level++) {
      for (let j = 0; j < b; j++) if (depth[j] < 0 && depth[r[j]] === level - 1) { depth[j] = level; done.push(j); }
    }
    if (done.length < b) throw new FormatError('pose stream bone references form a cycle');
    for (const j of done) {
      if (r[j] < 0) continue;
      for (let f = 0; f < k; f++) {
        const o = f * c + g * 3 * b;
        for (let a = 0; a < 3; a++) D[o + 3 * j + a] += D[o + 3 * r[j] + a];
      }
    }
  }
  for (let o = 0; o < order; o++) for (let i = c; i < n; i++) D[i] += D[i - c];
  return D;
}

/** quat_to_matrix of a unit quaternion (w, x, y, z) -> row-major 9 values. */
export function quatToMatrix(w, x, y, z) {
  return [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
    2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
    2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)];
}

/** quat_from_matrix (Shepperd) of a row-major 3x3 -> [w, x, y, z], w >= 0. */
export function quatFromMatrix(m) {
  const [m00, m01, m02, m10, m11, m12, m20, m21, m22] = m;
  const cand = [
    [1 + m00 + m11 + m22, m21 - m12, m02 - m20, m10 - m01],
    [m21 - m12, 1 + m00 - m11 - m22, m01 + m10, m02 + m20],
    [m02 - m20, m01 + m10, 1 - m00 + m11 - m22, m12 + m21],
    [m10 - m01, m02 + m20, m12 + m21, 1 - m00 - m11 + m22]];
  const piv = [m00 + m11 + m22, m00 - m11 - m22, -m00 + m11 - m22, -m00 - m11 + m22];
  const q = cand[piv.indexOf(Math.max(...piv))];
  let n = Math.hypot(...q);
  if (q[0] < 0) n = -n;
  return q.map((v) => v / n);
}

/** The translation quantizer of a rotvec or quat16 header: {tmax, lo, span}. */
function translationGrid(header) {
  const lo = header.t_lo, span = header.t_span;
  if (!Array.isArray(lo) || !Array.isArray(span) || lo.length !== 3 || span.length !== 3) throw new FormatError('pose header translation range is malformed');
  return { tmax: 2 ** +(header.bits ?? 16) - 1, lo, span };
}

/** Writes one bone's pose at out[o..o+16): rows [R | T] of the unit quaternion q and the coded
 * translation U[t..t+3) (the moved center when cj is given: T = coded - R cj), then q. */
function putPose(out, o, q, U, t, grid, cj) {
  const R = quatToMatrix(...q);
  const T = [0, 1, 2].map((a) => (U[t + a] / grid.tmax) * grid.span[a] + grid.lo[a]);
  if (cj) for (let a = 0; a < 3; a++) T[a] -= R[3 * a] * cj[0] + R[3 * a + 1] * cj[1] + R[3 * a + 2] * cj[2];
  for (let r = 0; r < 3; r++) { out.set(R.slice(3 * r, 3 * r + 3), o + 4 * r); out[o + 4 * r + 3] = T[r]; }
  out.set(q, o + 12);
}

/** decode_poses -> {k, b, data: Float32Array(k * b * 16)} (the GPU layout described above). */
export async function decodePoses(payload, header) {
  const { mode, compression } = header;
  const k = +header.frames, b = +header.bones;
  if (!mode || !compression || !(k >= 0) || !(b >= 0)) throw new FormatError('pose header is malformed');
  const bits = +(header.bits ?? 16);
  if (!(bits >= 8 && bits <= 16)) throw new FormatError(`pose header bits is ${header.bits}, expected 8 to 16`);
  const raw = await decompress(compression, payload);
  const out = new Float32Array(k * b * 16);
  const order = +(header.order ?? 1);
  if (mode === 'rotvec') {
    const c = b * 6;
    const U = rotvecInts(raw, k, b, order);
    const step = 2 / (2 ** (bits - 1) - 1);
    const grid = translationGrid(header), centers = header.centers;
    for (let f = 0; f < k; f++) {
      for (let j = 0; j < b; j++) {
        const v = [0, 1, 2].map((a) => U[f * c + 3 * j + a] * step);
        const t = Math.hypot(...v);
        const h = t > 0 ? Math.sin(t / 2) / t : 0.5;
        const w = Math.cos(t / 2), x = v[0] * h, y = v[1] * h, z = v[2] * h;
        putPose(out, (f * b + j) * 16, [w, x, y, z], U, f * c + 3 * b + 3 * j, grid, centers && centers[j]);
      }
    }
  } else if (mode === 'quat16') {
    const c = b * 7;
    const U = undeltaPlanes(raw, k, c, order);
    const grid = translationGrid(header), centers = header.centers;
    for (let f = 0; f < k; f++) {
      for (let j = 0; j < b; j++) {
        const qi = [0, 1, 2, 3].map((a) => { const v = U[f * c + 4 * j + a]; return v >= 32768 ? v - 65536 : v; });
        const n = Math.hypot(...qi);
        if (n === 0) throw new FormatError('pose stream holds a zero quaternion');
        const [w, x, y, z] = qi.map((v) => v / n);
        putPose(out, (f * b + j) * 16, [w, x, y, z], U, f * c + 4 * b + 3 * j, grid, centers && centers[j]);
      }
    }
  } else if (mode === 'affine32') {
    const c = b * 24;
    const U = undeltaPlanes(raw, k, c, order);
    const u32 = new Uint32Array(1), f32 = new Float32Array(u32.buffer);
    for (let f = 0; f < k; f++) {
      for (let j = 0; j < b; j++) {
        const A = [];
        for (let e = 0; e < 12; e++) {
          u32[0] = (U[f * c + 12 * j + e] * 65536 + U[f * c + 12 * b + 12 * j + e]) >>> 0;
          A.push(f32[0]);
        }
        const o = (f * b + j) * 16;
        out.set(A, o);
        out.set(quatFromMatrix([A[0], A[1], A[2], A[4], A[5], A[6], A[8], A[9], A[10]]), o + 12);
      }
    }
  } else {
    throw new FormatError(`unknown pose mode ${mode}`);
  }
  return { k, b, data: out };
}
