// The vertex-domain rest package ("rest_domain": "vertices", connectivity "original"): the input
// mesh itself, its rest positions and faces in one Draco mesh (`mesh`, each Draco vertex carrying
// its input index as a generic uint32 attribute), its skinning influences (`weights`) and, with
// ORCS, its centers of rotation (`centers`). Mirrors the Python decoder of these members; the
// arrays come back in the input's vertex order, ready to upload as vertex attributes.

import { fromBytePlanesZigzag, unxz } from './bytes.js';
import { decodeDracoMesh, renumberFaces } from './connectivity.js';
import { get } from './decoder.js';
import { FormatError } from './errors.js';

/**
 * `mesh` member -> {rest: Float32Array (3n, input order), faces: Uint32Array (3m, input numbering),
 * order: Int32Array (n): Draco vertex j is input vertex order[j] (the traversal order)}.
 */
export async function decodeVertexMesh(data, n, m) {
  const { P, Fd, G: idx } = await decodeDracoMesh(data, 'mesh member', (np, nf) => {
    if (np !== n || nf !== m) {
      throw new FormatError(`mesh member holds ${np} vertices and ${nf} faces, the manifest ${n} and ${m}`);
    }
  }, true);
  const seen = new Uint8Array(n);
  const order = new Int32Array(n);
  const rest = new Float32Array(3 * n);
  for (let j = 0; j < n; j++) {
    const v = idx[j];
    if (v >= n || seen[v]) throw new FormatError('mesh member: the input indices are not a permutation of the vertices');
    seen[v] = 1;
    order[j] = v;
    rest[3 * v] = P[3 * j];
    rest[3 * v + 1] = P[3 * j + 1];
    rest[3 * v + 2] = P[3 * j + 2];
  }
  return { rest, faces: renumberFaces(Fd, order, 'mesh member'), order };
}

/**
 * `weights` member -> {bones: Int32Array (4n), weights: Float32Array (4n)}, input vertex order,
 * four slots a vertex (unused slots: the previous slot's bone, weight 0).
 *
 * Layout (traversal order): n influence counts c_j (1..K, one byte each); the sum(c) bone indices
 * (each vertex's c_j, strictly ascending); the sum(c - 1) quantized weights (each vertex's first
 * c_j - 1, the last one is L - the others, L = 2^b - 1; every weight above zero). An index takes
 * one byte with at most 256 bones, a weight one byte with b <= 8; else two, its stream stored as
 * the high bytes, then the low bytes. The whole lzma'd.
 */
export async function decodeVertexWeights(data, order, K, bits, bones) {
  const n = order.length;
  if (!(K >= 1 && K <= 4) || !(bits >= 1 && bits <= 16) || !(bones >= 1)) {
    throw new FormatError(`weights member: ${K} influences of ${bits} bits over ${bones} bones is not a valid layout`);
  }
  const wi = bones - 1 < 256 ? 1 : 2;
  const L = 2 ** bits - 1;
  const ww = L < 256 ? 1 : 2;
  const raw = await unxz(data, 'weights member');
  if (raw.length < n) throw new FormatError(`weights member holds ${raw.length} bytes, fewer than its ${n} influence counts`);
  let total = 0;
  for (let j = 0; j < n; j++) {
    const c = raw[j];
    if (c < 1 || c > K) throw new FormatError(`weights member's influence counts are not within 1..${K}`);
    total += c;
  }
  const need = n + wi * total + ww * (total - n);
  if (raw.length !== need) throw new FormatError(`weights member holds ${raw.length} bytes, its counts need ${need}`);
  const ib = n, wb = n + wi * total, nw = total - n;
  const index = (i) => (wi === 1 ? raw[ib + i] : (raw[ib + i] << 8) | raw[ib + total + i]);
  const weight = (i) => (ww === 1 ? raw[wb + i] : (raw[wb + i] << 8) | raw[wb + nw + i]);
  const outB = new Int32Array(4 * n);
  const outW = new Float32Array(4 * n);
  let pi = 0, pw = 0;
  for (let j = 0; j < n; j++) {
    const c = raw[j];
    const v = order[j];
    let sum = 0, prev = -1;
    for (let s = 0; s < 4; s++) {
      if (s < c) {
        const b = index(pi++);
        if (b >= bones || b <= prev) throw new FormatError("weights member's bone indices are beyond the skeleton or not ascending");
        prev = b;
        let q;
        if (s < c - 1) {
          q = weight(pw++);
          sum += q;
        } else {
          q = L - sum;
        }
        if (q <= 0) throw new FormatError(`weights member's weights do not sum to ${L} with every influence above zero`);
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
  if (o.mesh !== 'draco') throw new FormatError(`unknown rest mesh encoding ${o.mesh}`);
  const n = +get(m, 'original', 'vertices'), nf = +get(m, 'original', 'faces');
  const bones = +get(m, 'skeleton', 'bones');
  const offset = get(m, 'model', 'offset').map(Number);
  const size = [].concat(get(m, 'model', 'size')).map(Number);
  while (size.length < 3) size.push(size[0]);
  const { rest, faces, order } = await decodeVertexMesh(need('mesh'), n, nf);
  const K = +get(m, 'original', 'influences'), bits = +get(m, 'original', 'weight_bits');
  const w = await decodeVertexWeights(need('weights'), order, K, bits, bones);
  let centers = null;
  if (get(m, 'skinning', 'method') === 'orcs') centers = await decodeVertexCenters(need('centers'), order, offset, size);
  return { domain: 'vertices', n, rest, faces, order, bones: w.bones, weights: w.weights, centers, offset, size };
}
