// Per-frame bone poses (skingim/poses.py decode_poses): "quat16" (quaternions and translations on a
// `bits` grid, temporal prediction of order 1 or 2, high/low byte planes, lzma or zlib) and
// "affine32" (float32 3x4 matrices, bit patterns differenced). The result is packed for the GPU:
// per frame and bone 4 RGBA32F texels, rows [R | T] and the unit quaternion (w, x, y, z).

import { unxz } from './bytes.js';
import { FormatError } from './errors.js';

async function decompress(method, data) {
  if (method === 'lzma') return unxz(data, 'pose stream');
  if (method === 'zlib') {
    try {
      const s = new Response(data).body.pipeThrough(new DecompressionStream('deflate'));
      return new Uint8Array(await new Response(s).arrayBuffer());
    } catch (exc) {
      throw new FormatError(`pose stream is corrupt: ${exc.message}`);
    }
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

/** decode_poses -> {k, b, data: Float32Array(k * b * 16)} (the GPU layout described above). */
export async function decodePoses(payload, header) {
  const { mode, compression } = header;
  const k = +header.frames, b = +header.bones;
  if (!mode || !compression || !(k >= 0) || !(b >= 0)) throw new FormatError('pose header is malformed');
  const raw = await decompress(compression, payload);
  const out = new Float32Array(k * b * 16);
  const order = +(header.order ?? 1);
  if (mode === 'quat16') {
    const c = b * 7;
    const U = undeltaPlanes(raw, k, c, order);
    const tmax = 2 ** +(header.bits ?? 16) - 1;
    const lo = header.t_lo, span = header.t_span, centers = header.centers;
    for (let f = 0; f < k; f++) {
      for (let j = 0; j < b; j++) {
        const qi = [0, 1, 2, 3].map((a) => { const v = U[f * c + 4 * j + a]; return v >= 32768 ? v - 65536 : v; });
        const n = Math.hypot(...qi);
        if (n === 0) throw new FormatError('pose stream holds a zero quaternion');
        const [w, x, y, z] = qi.map((v) => v / n);
        const R = quatToMatrix(w, x, y, z);
        const T = [0, 1, 2].map((a) => (U[f * c + 4 * b + 3 * j + a] / tmax) * span[a] + lo[a]);
        if (centers) {
          const cj = centers[j];
          for (let a = 0; a < 3; a++) T[a] -= R[3 * a] * cj[0] + R[3 * a + 1] * cj[1] + R[3 * a + 2] * cj[2];
        }
        const o = (f * b + j) * 16;
        for (let r = 0; r < 3; r++) { out.set(R.slice(3 * r, 3 * r + 3), o + 4 * r); out[o + 4 * r + 3] = T[r]; }
        out.set([w, x, y, z], o + 12);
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
