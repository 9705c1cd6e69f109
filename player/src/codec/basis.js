// The residual basis of the vertex-domain rest package (skingim/codec/basis.py): m displacement
// fields sent once (`basis`), and per segment the frames' integer coefficients (`coefs`). A
// frame's offset w_j B_j c_fj (summed over j) is added to the skinned vertices before the
// corrections; the player folds both into one dense correction set per frame.

import { fromBytePlanesZigzag, unxz } from '../bytes.js';
import { FormatError } from '../errors.js';

const MAX_COMPONENTS = 256;

/** The manifest's stream.basis checked -> {m, scales} (basis.py BasisInfo.from_json). */
export function basisInfo(b) {
  const m = b ? +b.components : NaN;
  const scales = b && Array.isArray(b.scales) ? b.scales.map(Number) : [];
  if (!(m >= 1 && m <= MAX_COMPONENTS) || scales.length !== m || !scales.every(Number.isFinite)) {
    throw new FormatError(`manifest entry stream.basis holds ${m} components with ${scales.length} scales (1..${MAX_COMPONENTS} finite scales, one per component)`);
  }
  if ((b.member ?? 'basis') !== 'basis' || (b.coefs ?? 'coefs') !== 'coefs') throw new FormatError('manifest entry stream.basis names unknown members');
  return { m, scales };
}

/**
 * decode_basis: `basis` member -> Float64Array (m * 3n) of integers: field j's vertex v axis a at
 * 3n j + 3 v + a, input order. Layout: 3m rows of n values (row 3j + a), traversal order, each the
 * differences along it; zigzag, four byte planes, lzma.
 */
export async function decodeBasis(data, order, m) {
  const n = order.length;
  const raw = await unxz(data, 'basis member');
  if (raw.length !== 12 * m * n) throw new FormatError(`basis member holds ${raw.length} bytes, expected ${12 * m * n}`);
  const rows = fromBytePlanesZigzag(raw, 3 * m, n);
  const out = new Float64Array(3 * m * n);
  for (let j = 0; j < m; j++) {
    for (let a = 0; a < 3; a++) {
      const r = rows[3 * j + a];
      let acc = 0;
      for (let t = 0; t < n; t++) {
        acc += r[t];
        out[3 * n * j + 3 * order[t] + a] = acc;
      }
    }
  }
  return out;
}

/** basis_fields: the integer fields scaled by w_j -> Float32Array (m * 3n), same layout. */
export function basisFields(B, scales) {
  const m = scales.length, n3 = B.length / m;
  const out = new Float32Array(B.length);
  for (let j = 0; j < m; j++) for (let i = 0; i < n3; i++) out[n3 * j + i] = B[n3 * j + i] * scales[j];
  return out;
}

/** `coefs` member of a segment of f frames -> Float64Array (f * m), frame-major. */
export async function decodeCoefs(data, f, m) {
  const raw = await unxz(data, 'coefs member');
  if (raw.length !== 4 * f * m) throw new FormatError(`coefs member holds ${raw.length} bytes, expected ${4 * f * m}`);
  const rows = fromBytePlanesZigzag(raw, m, f);
  const out = new Float64Array(f * m);
  for (let j = 0; j < m; j++) {
    let acc = 0;
    for (let i = 0; i < f; i++) out[i * m + j] = acc += rows[j][i];
  }
  return out;
}

/**
 * Frame j's dense correction set: the basis offset of every vertex plus the frame's sparse
 * corrections (fix or null) -> {ids: 0..n-1, values: Float32Array (3n)}; `ids` is shared.
 */
export function denseFix(fields, coefs, j, m, fix, ids) {
  const n3 = fields.length / m;
  const values = new Float32Array(n3);
  for (let c = 0; c < m; c++) {
    const w = coefs[j * m + c];
    if (w === 0) continue;
    const base = c * n3;
    for (let i = 0; i < n3; i++) values[i] += w * fields[base + i];
  }
  if (fix) {
    for (let q = 0; q < fix.ids.length; q++) {
      const v = 3 * fix.ids[q];
      values[v] += fix.values[3 * q];
      values[v + 1] += fix.values[3 * q + 1];
      values[v + 2] += fix.values[3 * q + 2];
    }
  }
  return { ids, values };
}
