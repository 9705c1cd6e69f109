// The rest mesh of the vertex-domain rest package (skingim/codec/rest_mesh.py, member mesh): the
// input's rest positions and faces in one Draco mesh with the input's vertex numbering, and the
// surface attributes (UV set 0, normals, COLOR_0) as Draco attributes; the arrays come back in the
// input's vertex order, ready to upload as vertex attributes.

import { unxz, unzigzag, view } from '../bytes.js';
import { FormatError } from '../errors.js';
import { decodeDracoMesh, renumberFaces } from './draco.js';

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
 * The mesh member's surface attributes (decodeDracoMesh `att`, per Draco vertex) in the input's
 * vertex order: Draco vertex j is input vertex idx[j] (the copies of a split vertex carry its
 * values; the last copy's are kept, as numpy's rest[idx] = a does); normals made unit length.
 */
function surfaceAttributes(att, idx, n) {
  const out = {};
  for (const [key, a] of Object.entries(att)) {
    const c = a.length / idx.length;
    const b = new Float32Array(c * n);
    for (let j = 0; j < idx.length; j++) for (let k = 0; k < c; k++) b[c * idx[j] + k] = a[c * j + k];
    if (key === 'normals') {
      for (let i = 0; i < n; i++) {
        const l = Math.max(Math.hypot(b[3 * i], b[3 * i + 1], b[3 * i + 2]), 1e-30);
        for (let k = 0; k < 3; k++) b[3 * i + k] /= l;
      }
    }
    out[key] = b;
  }
  return out;
}

/**
 * `mesh` member -> {rest: Float32Array (3n, input order), faces: Uint32Array (3m, input numbering),
 * order: Int32Array (n): Draco vertex j is input vertex order[j] (the traversal order), att: the
 * surface attributes in input order (uv 2n, normals 3n, colors 4n, each where the mesh has them)}.
 * Layout "draco": the Draco mesh alone, each vertex carrying its input index as a generic uint32
 * attribute; "draco-order": a 4-byte little-endian length, the Draco mesh, then the xz'd input
 * indices in Draco's vertex order as LEB128 varints of zigzag differences (the first from 0).
 */
export async function decodeRestMesh(data, n, m, layout = 'draco') {
  // Draco cuts a non-manifold vertex into one copy per fan: p >= n vertices whose input indices
  // cover 0..n-1, the copies after the first in Draco's order holding the same position
  let p = n;
  const check = (np, nf) => {
    p = np;
    if (np < n || np > Math.max(n, 3 * m) || nf !== m) {
      throw new FormatError(`mesh member holds ${np} vertices and ${nf} faces, the manifest ${n} and ${m}`);
    }
  };
  let P, Fd, idx, att;
  if (layout === 'draco') {
    ({ P, Fd, G: idx, att } = await decodeDracoMesh(data, 'mesh member', check, true));
  } else if (layout === 'draco-order') {
    const size = data.length >= 4 ? view(data).getUint32(0, true) : Infinity;
    if (size > data.length - 4) throw new FormatError(`mesh member is corrupt: it holds ${data.length} bytes, fewer than its Draco mesh`);
    ({ P, Fd, att } = await decodeDracoMesh(data.subarray(4, 4 + size), 'mesh member', check));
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
  return { rest, faces: renumberFaces(Fd, idx, 'mesh member'), order, att: surfaceAttributes(att, idx, n) };
}

