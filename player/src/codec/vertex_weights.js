// The skinning influences of the vertex-domain rest package (skingim/codec/vertex_weights.py,
// member weights): per input vertex 1 to 4 bones and their quantized weights, in the Draco
// traversal order, in both layouts ("counts-indices-weights", the first, and "previous-vertex").

import { unxz, unzigzag } from '../bytes.js';
import { FormatError } from '../errors.js';

/** A stream of values of w bytes (w = 2: all high bytes, then all low bytes) at `at`, count `len`. */
function reader(raw, at, len, w) {
  return w === 1 ? (i) => raw[at + i] : (i) => (raw[at + i] << 8) | raw[at + len + i];
}

const sumError = (L) => new FormatError(`weights member's weights do not sum to ${L} with every influence above zero`);

/**
 * Layout "counts-indices-weights": n influence counts c_j (1..K); the sum(c) bone indices; the
 * sum(c - 1) quantized weights (each vertex's first c_j - 1) -> {cnt, B, Q} in traversal order,
 * four slots a vertex (Q of the last used slot left 0).
 */
function decodeFirst(raw, n, K, wi, ww) {
  if (raw.length < n) throw new FormatError(`weights member holds ${raw.length} bytes, fewer than its ${n} influence counts`);
  let total = 0;
  for (let j = 0; j < n; j++) {
    const c = raw[j];
    if (c < 1 || c > K) throw new FormatError(`weights member's influence counts are not within 1..${K}`);
    total += c;
  }
  const need = n + wi * total + ww * (total - n);
  if (raw.length !== need) throw new FormatError(`weights member holds ${raw.length} bytes, its counts need ${need}`);
  const index = reader(raw, n, total, wi), weight = reader(raw, n + wi * total, total - n, ww);
  const cnt = raw.subarray(0, n), B = new Int32Array(4 * n), Q = new Int32Array(4 * n);
  let pi = 0, pw = 0;
  for (let j = 0; j < n; j++) {
    for (let s = 0; s < cnt[j]; s++) {
      B[4 * j + s] = index(pi++);
      if (s < cnt[j] - 1) Q[4 * j + s] = weight(pw++);
    }
  }
  return { cnt, B, Q };
}

/**
 * The mesh neighbours of every vertex that come before it in the traversal, vertex j - 1 left
 * out, latest first (skingim.codec.vertex_weights.earlier_neighbours) -> {first: Int32Array
 * (n + 1), u: Int32Array}: the neighbour of rank r of vertex t is u[first[t] + r] while that is
 * below first[t + 1]. `faces` in the input's numbering, `order` the traversal order.
 */
function earlierNeighbours(faces, order) {
  const n = order.length;
  const pos = new Int32Array(n);
  for (let j = 0; j < n; j++) pos[order[j]] = j;
  const codes = new Float64Array(faces.length);
  let k = 0;
  for (let f = 0; f < faces.length; f += 3) {
    for (let e = 0; e < 3; e++) {
      const a = pos[faces[f + e]], b = pos[faces[f + ((e + 1) % 3)]];
      const t = Math.max(a, b), u = Math.min(a, b);
      if (u < t - 1) codes[k++] = t * n + (n - 1 - u);
    }
  }
  const sorted = codes.subarray(0, k).sort();
  const first = new Int32Array(n + 1), u = new Int32Array(k);
  let m = 0;
  for (let i = 0; i < k; i++) {
    if (i > 0 && sorted[i] === sorted[i - 1]) continue;
    const t = Math.floor(sorted[i] / n);
    u[m++] = n - 1 - (sorted[i] - t * n);
    first[t + 1]++;
  }
  for (let t = 0; t < n; t++) first[t + 1] += first[t];
  return { first, u: u.subarray(0, m) };
}

/**
 * Layout "previous-vertex": n bytes s_j (0: the bone set of vertex j - 1 again; K + 1 + r: the set
 * of the earlier mesh neighbour of rank r; else c_j); the ascending bone indices of the vertices
 * with 1 <= s_j <= K; the zigzag residuals of the coded slots (a vertex's first c_j - 1) whose bone
 * is a coded slot of the vertex's parent too (vertex j - 1, or with s_j > K that neighbour),
 * against that weight; the other coded slots' weights -> {cnt, B, Q} as decodeFirst.
 */
function decodePrevious(raw, n, K, wi, ww, wd, L, faces, order) {
  if (raw.length < n) throw new FormatError(`weights member holds ${raw.length} bytes, fewer than its ${n} influence counts`);
  const cnt = new Uint8Array(n), ref = new Int32Array(n), parent = new Int32Array(n);
  let nbr = null, ni = 0;
  for (let j = 0; j < n; j++) {
    const s = raw[j];
    if (j === 0 && s === 0) throw new FormatError("weights member's first vertex repeats a bone set");
    if (s > K) {
      nbr = nbr || earlierNeighbours(faces, order);
      const at = nbr.first[j] + s - K - 1;
      if (at >= nbr.first[j + 1]) throw new FormatError('weights member refers to a mesh neighbour a vertex does not have');
      ref[j] = nbr.u[at];
      parent[j] = ref[j];
    } else {
      ref[j] = s === 0 ? j - 1 : j;
      parent[j] = j - 1;
    }
    cnt[j] = ref[j] === j ? s : cnt[ref[j]];
    if (ref[j] === j) ni += s;
  }
  if (raw.length < n + wi * ni) throw new FormatError(`weights member holds ${raw.length} bytes, its counts need at least ${n + wi * ni}`);
  const index = reader(raw, n, ni, wi);
  const B = new Int32Array(4 * n), src = new Int8Array(4 * n).fill(-1);
  let pi = 0, npred = 0, nraw = 0;
  for (let j = 0; j < n; j++) {
    const c = cnt[j], p = parent[j];
    for (let s = 0; s < c; s++) B[4 * j + s] = ref[j] === j ? index(pi++) : B[4 * ref[j] + s];
    for (let s = 0; s < c - 1; s++) {
      for (let t = 0; p >= 0 && t < cnt[p] - 1; t++) if (B[4 * p + t] === B[4 * j + s]) src[4 * j + s] = t;
      if (src[4 * j + s] >= 0) npred++; else nraw++;
    }
  }
  const at = n + wi * ni, need = at + wd * npred + ww * nraw;
  if (raw.length !== need) throw new FormatError(`weights member holds ${raw.length} bytes, its counts need ${need}`);
  const resid = reader(raw, at, npred, wd), weight = reader(raw, at + wd * npred, nraw, ww);
  const Q = new Int32Array(4 * n);
  let ip = 0, ir = 0;
  for (let j = 0; j < n; j++) {
    for (let s = 0; s < cnt[j] - 1; s++) {
      const t = src[4 * j + s];
      const q = t >= 0 ? Q[4 * parent[j] + t] + unzigzag(resid(ip++)) : weight(ir++);
      if (q < 1 || q > L) throw sumError(L);
      Q[4 * j + s] = q;
    }
  }
  return { cnt, B, Q };
}

/**
 * `weights` member -> {bones: Int32Array (4n), weights: Float32Array (4n)}, input vertex order,
 * four slots a vertex (unused slots: the previous slot's bone, weight 0). `layout` is the
 * manifest's original.weights (absent: "counts-indices-weights", else "previous-vertex", which
 * needs the faces, input numbering). In both,
 * vertices in the traversal order, an index takes one byte with at most 256 bones, a weight one
 * byte with b <= 8 (a residual with 2 L < 256); else two, the stream stored as the high bytes,
 * then the low bytes; the last used slot's weight is L minus the others, L = 2^b - 1; xz'd.
 */
export async function decodeVertexWeights(data, order, K, bits, bones, layout = undefined, faces = null) {
  const n = order.length;
  if (!(K >= 1 && K <= 4) || !(bits >= 1 && bits <= 16) || !(bones >= 1)) {
    throw new FormatError(`weights member: ${K} influences of ${bits} bits over ${bones} bones is not a valid layout`);
  }
  if (layout !== undefined && layout !== null && layout !== 'previous-vertex') throw new FormatError(`unknown weights layout ${layout}`);
  const wi = bones - 1 < 256 ? 1 : 2;
  const L = 2 ** bits - 1;
  const ww = L < 256 ? 1 : 2, wd = 2 * L < 256 ? 1 : 2;
  const raw = await unxz(data, 'weights member');
  const { cnt, B, Q } = layout === 'previous-vertex' ? decodePrevious(raw, n, K, wi, ww, wd, L, faces, order) : decodeFirst(raw, n, K, wi, ww);
  const outB = new Int32Array(4 * n);
  const outW = new Float32Array(4 * n);
  for (let j = 0; j < n; j++) {
    const c = cnt[j];
    const v = order[j];
    let sum = 0, prev = -1;
    for (let s = 0; s < 4; s++) {
      if (s < c) {
        const b = B[4 * j + s];
        if (b >= bones || b <= prev) throw new FormatError("weights member's bone indices are beyond the skeleton or not ascending");
        prev = b;
        const q = s < c - 1 ? Q[4 * j + s] : L - sum;
        sum += q;
        if (q <= 0) throw sumError(L);
        outB[4 * v + s] = b;
        outW[4 * v + s] = q / L;
      } else {
        outB[4 * v + s] = prev;
        outW[4 * v + s] = 0;
      }
    }
  }
  return { bones: outB, weights: outW };
}

