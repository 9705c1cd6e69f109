// The vertex-domain rest package ("rest_domain": "vertices", connectivity "original"): the input
// mesh itself, its rest positions and faces in one Draco mesh with the input's vertex numbering
// (`mesh`), its skinning influences (`weights`) and, with ORCS, its centers of rotation
// (`centers`). Mirrors the Python decoder of these members (skingim.codec.rest_mesh,
// vertex_weights, vertex_centers) in both layouts of each; the arrays come back in the input's
// vertex order, ready to upload as vertex attributes.

import { fromBytePlanesZigzag, unxz, unzigzag, view } from './bytes.js';
import { decodeDracoMesh, renumberFaces } from './connectivity.js';
import { get } from './decoder.js';
import { FormatError } from './errors.js';

const VARINT_BYTES = 5;

/**
 * LEB128 varints of zigzag differences -> Int32Array (n) of their running sums (the input index
 * of every Draco vertex); exactly n whole values of at most five bytes.
 */
function varintOrder(raw, n) {
  const order = new Int32Array(n);
  let j = 0, acc = 0, z = 0, shift = 0, len = 0;
  for (let i = 0; i < raw.length; i++) {
    const b = raw[i];
    z += (b & 0x7f) * 2 ** shift;
    shift += 7;
    len++;
    if (b & 0x80) {
      if (len >= VARINT_BYTES) throw new FormatError(`mesh member's vertex order holds a value longer than ${VARINT_BYTES} bytes`);
      continue;
    }
    if (j >= n) throw new FormatError(`mesh member's vertex order holds more than ${n} values`);
    acc += unzigzag(z);
    order[j++] = acc;
    z = 0; shift = 0; len = 0;
  }
  if (j !== n || len) throw new FormatError(`mesh member's vertex order holds ${j} whole values, expected ${n}`);
  return order;
}

/**
 * `mesh` member -> {rest: Float32Array (3n, input order), faces: Uint32Array (3m, input numbering),
 * order: Int32Array (n): Draco vertex j is input vertex order[j] (the traversal order)}.
 * Layout "draco": the Draco mesh alone, each vertex carrying its input index as a generic uint32
 * attribute; "draco-order": a 4-byte little-endian length, the Draco mesh, then the xz'd input
 * indices in Draco's vertex order as LEB128 varints of zigzag differences (the first from 0).
 */
export async function decodeVertexMesh(data, n, m, layout = 'draco') {
  // Draco cuts a non-manifold vertex into one copy per fan: p >= n vertices whose input indices
  // cover 0..n-1, the copies after the first in Draco's order holding the same position
  let p = n;
  const check = (np, nf) => {
    p = np;
    if (np < n || np > Math.max(n, 3 * m) || nf !== m) {
      throw new FormatError(`mesh member holds ${np} vertices and ${nf} faces, the manifest ${n} and ${m}`);
    }
  };
  let P, Fd, idx;
  if (layout === 'draco') {
    ({ P, Fd, G: idx } = await decodeDracoMesh(data, 'mesh member', check, true));
  } else if (layout === 'draco-order') {
    const size = data.length >= 4 ? view(data).getUint32(0, true) : Infinity;
    if (size > data.length - 4) throw new FormatError(`mesh member is corrupt: it holds ${data.length} bytes, fewer than its Draco mesh`);
    ({ P, Fd } = await decodeDracoMesh(data.subarray(4, 4 + size), 'mesh member', check));
    const raw = await unxz(data.subarray(4 + size), "mesh member's vertex order");
    idx = varintOrder(raw, p);
  } else {
    throw new FormatError(`unknown rest mesh encoding ${layout}`);
  }
  const seen = new Uint8Array(n);
  const order = new Int32Array(n);
  const rest = new Float32Array(3 * n);
  let t = 0;
  for (let j = 0; j < p; j++) {
    const v = idx[j];
    if (!(v >= 0 && v < n)) throw new FormatError("mesh member's input indices do not cover the vertices once each (copies of split vertices aside)");
    if (seen[v]) {
      if (rest[3 * v] !== P[3 * j] || rest[3 * v + 1] !== P[3 * j + 1] || rest[3 * v + 2] !== P[3 * j + 2]) {
        throw new FormatError("mesh member's copies of a split vertex hold different positions");
      }
      continue;
    }
    seen[v] = 1;
    order[t++] = v;
    rest[3 * v] = P[3 * j];
    rest[3 * v + 1] = P[3 * j + 1];
    rest[3 * v + 2] = P[3 * j + 2];
  }
  if (t !== n) throw new FormatError("mesh member's input indices do not cover the vertices once each (copies of split vertices aside)");
  return { rest, faces: renumberFaces(Fd, idx, 'mesh member'), order };
}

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

/**
 * `centers` member (ORCS) -> Float32Array (3n) in input order: 16-bit positions in the
 * quantization box, traversal order, per channel the zigzag differences along it as four byte
 * planes (most significant first), lzma.
 */
export async function decodeVertexCenters(data, order, offset, size) {
  const n = order.length;
  const raw = await unxz(data, 'centers member');
  if (raw.length !== 12 * n) throw new FormatError(`centers member holds ${raw.length} bytes, expected ${12 * n}`);
  const p = fromBytePlanesZigzag(raw, 3, n);
  const C = new Float32Array(3 * n);
  for (let c = 0; c < 3; c++) {
    let acc = 0;
    for (let j = 0; j < n; j++) {
      acc += p[c][j];
      if (acc < 0 || acc > 65535) throw new FormatError('centers member holds values outside 16 bits');
      C[3 * order[j] + c] = (acc / 65535) * size[c] + offset[c];
    }
  }
  return C;
}

/** The whole vertex-domain rest package -> what Renderer.setup needs for its vertex path. */
export async function readVertexRestPackage(members, m) {
  const need = (name) => {
    const d = members.get(name);
    if (!d) throw new FormatError(`member ${name} is missing`);
    return d;
  };
  const o = get(m, 'original');
  if (o.mesh !== 'draco' && o.mesh !== 'draco-order') throw new FormatError(`unknown rest mesh encoding ${o.mesh}`);
  const n = +get(m, 'original', 'vertices'), nf = +get(m, 'original', 'faces');
  const bones = +get(m, 'skeleton', 'bones');
  const offset = get(m, 'model', 'offset').map(Number);
  const size = [].concat(get(m, 'model', 'size')).map(Number);
  while (size.length < 3) size.push(size[0]);
  const { rest, faces, order } = await decodeVertexMesh(need('mesh'), n, nf, o.mesh);
  const K = +get(m, 'original', 'influences'), bits = +get(m, 'original', 'weight_bits');
  const w = await decodeVertexWeights(need('weights'), order, K, bits, bones, o.weights, faces);
  let centers = null;
  if (get(m, 'skinning', 'method') === 'orcs') centers = await decodeVertexCenters(need('centers'), order, offset, size);
  return { domain: 'vertices', n, rest, faces, order, bones: w.bones, weights: w.weights, centers, offset, size };
}
