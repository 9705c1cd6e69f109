// The input's faces of connectivity "original" (skingim/codec/faces.py, member faces): "draco-index"
// (Draco Edgebreaker with each vertex's own index as its position) or "canon-lzma" (the canonical
// faces, first index as differences, the other two relative to it, zigzag, lzma). The faces come
// back in the input's numbering as Draco lists them (the Python decoder also sorts them
// canonically; the order of triangles does not matter for drawing).

import { unxz } from '../bytes.js';
import { FormatError } from '../errors.js';
import { decodeDracoMesh, renumberFaces } from './draco.js';

async function dracoDecode(data, n, m) {
  const counts = 'faces member does not hold the stored vertex and face counts';
  const { P, Fd } = await decodeDracoMesh(data, 'faces member', (np, nf) => {
    if (np !== n || nf !== m) throw new FormatError(counts);
  });
  const order = new Int32Array(n);
  const seen = new Uint8Array(n);
  for (let j = 0; j < n; j++) {
    const v = Math.round(P[3 * j]);
    if (v < 0 || v >= n || seen[v]) throw new FormatError(counts);
    seen[v] = 1;
    order[j] = v;
  }
  return { faces: renumberFaces(Fd, order, 'faces member'), order };
}

/** decode_faces -> {faces: Uint32Array (3m), order: Int32Array (n)}. */
export async function decodeFaces(data, encoding, n, m) {
  if (encoding === 'draco-index') return dracoDecode(data, n, m);
  if (encoding !== 'canon-lzma') throw new FormatError(`unknown face encoding ${encoding}`);
  const raw = await unxz(data, 'faces member');
  if (raw.length !== 12 * m) throw new FormatError(`faces member holds ${raw.length / 4} values, expected ${3 * m}`);
  const dv = new DataView(raw.buffer, raw.byteOffset, raw.byteLength);
  const zz = (i) => { const z = dv.getUint32(4 * i, true); return z & 1 ? -((z + 1) / 2) : z / 2; };
  const F = new Uint32Array(3 * m);
  let first = 0;
  for (let i = 0; i < m; i++) {
    first += zz(i);
    const a = first, b = first + zz(m + i), c = first + zz(2 * m + i);
    if (Math.min(a, b, c) < 0 || Math.max(a, b, c) >= n) throw new FormatError('faces member refers to vertices outside the mesh');
    F.set([a, b, c], 3 * i);
  }
  const order = new Int32Array(n);
  for (let i = 0; i < n; i++) order[i] = i;
  return { faces: F, order };
}

