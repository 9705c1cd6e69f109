// The ORCS centers of rotation of the vertex-domain rest package
// (skingim/codec/vertex_centers.py, member centers).

import { fromBytePlanesZigzag, unxz } from '../bytes.js';
import { FormatError } from '../errors.js';

/**
 * decode_vertex_centers: `centers` member (ORCS) -> Uint16Array (3n) in input order, 16-bit
 * positions in the quantization box (`dequantize` gives the positions); stored in traversal order,
 * per channel the zigzag differences along it as four byte planes (most significant first), lzma.
 */
export async function decodeVertexCenters(data, order) {
  const n = order.length;
  const raw = await unxz(data, 'centers member');
  if (raw.length !== 12 * n) throw new FormatError(`centers member holds ${raw.length} bytes, expected ${12 * n}`);
  const p = fromBytePlanesZigzag(raw, 3, n);
  const C = new Uint16Array(3 * n);
  for (let c = 0; c < 3; c++) {
    let acc = 0;
    for (let j = 0; j < n; j++) {
      acc += p[c][j];
      if (acc < 0 || acc > 65535) throw new FormatError('centers member holds values outside 16 bits');
      C[3 * order[j] + c] = acc;
    }
  }
  return C;
}

/** dequantize: 16-bit positions in the box (offset, size) -> Float32Array of positions. */
export function dequantize(Q, offset, size) {
  const out = new Float32Array(Q.length);
  for (let i = 0; i < Q.length; i++) out[i] = (Q[i] / 65535) * size[i % 3] + offset[i % 3];
  return out;
}
