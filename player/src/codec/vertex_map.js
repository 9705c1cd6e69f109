// The vertex map of connectivity "original" with the geometry image (skingim/codec/vertex_map.py,
// member vertex_map): every output vertex a combination of three texels, in the Draco traversal
// order; the texel ids as differences (first) and relative to the first, zigzag in four byte
// planes, then two barycentric coordinates on a 1/16 grid (the first is one minus the others), lzma.

import { fromBytePlanesZigzag, unxz } from '../bytes.js';
import { FormatError } from '../errors.js';

const BARY_STEP = 16;
const BARY_ZERO = 8;

/**
 * decode_vertex_map -> {texels: Int32Array (3n) linear texel indices, bary: Float32Array (3n)},
 * rows in the input's vertex order (the Python decoder builds the same rows as a sparse matrix).
 */
export async function decodeVertexMap(data, n, valid, order) {
  const raw = await unxz(data, 'vertex map');
  if (raw.length !== 14 * n) throw new FormatError(`vertex map holds ${raw.length} bytes, expected ${14 * n}`);
  const p = fromBytePlanesZigzag(raw.subarray(0, 12 * n), 3, n);
  const texels = new Int32Array(3 * n);
  const bary = new Float32Array(3 * n);
  let first = 0;
  for (let j = 0; j < n; j++) {
    first += p[0][j];
    const t = [first, first + p[1][j], first + p[2][j]];
    for (const x of t) if (x < 0 || x >= valid.length || !valid[x]) throw new FormatError('vertex map refers to texels that are not valid');
    const b1 = (raw[12 * n + j] - BARY_ZERO) / BARY_STEP;
    const b2 = (raw[13 * n + j] - BARY_ZERO) / BARY_STEP;
    const v = order[j];
    texels.set(t, 3 * v);
    bary.set([1 - b1 - b2, b1, b2], 3 * v);
  }
  return { texels, bary };
}
