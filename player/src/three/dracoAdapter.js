// A DRACOLoader stand-in for GLTFLoader where three's own DRACOLoader cannot run (node: it decodes in
// Web Workers): the same decodeDracoFile contract (attribute ids by three.js name, typed-array names
// from the glTF accessors), decoded by the player's Draco module (codec/draco.js, the vendored
// draco3d decoder). Pages use three's DRACOLoader itself (three.html).
import * as THREE from 'three';
import { draco } from '../codec/draco.js';

const DRACO_TYPES = {
  Float32Array: 'DT_FLOAT32', Int8Array: 'DT_INT8', Int16Array: 'DT_INT16', Int32Array: 'DT_INT32',
  Uint8Array: 'DT_UINT8', Uint16Array: 'DT_UINT16', Uint32Array: 'DT_UINT32',
};

/** THREE.BufferGeometry of a Draco mesh: the attributes `ids` names (three.js name -> Draco unique
 *  id) as the typed arrays `types` names, and the triangles. */
export async function decodeDracoGeometry(bytes, ids, types) {
  const D = await draco();
  const dec = new D.Decoder();
  const buf = new D.DecoderBuffer();
  const mesh = new D.Mesh();
  const ptrs = [];
  const alloc = (nb) => { const p = D._malloc(Math.max(nb, 4)); ptrs.push(p); return p; };
  try {
    const data = new Int8Array(bytes);
    buf.Init(data, data.byteLength);
    const st = dec.DecodeBufferToMesh(buf, mesh);
    if (!st.ok() || mesh.ptr === 0) throw new Error(`Draco decoding failed: ${st.error_msg()}`);
    const geometry = new THREE.BufferGeometry();
    const np = mesh.num_points();
    for (const [name, id] of Object.entries(ids)) {
      const attr = dec.GetAttributeByUniqueId(mesh, id);
      if (!attr || attr.ptr === 0) throw new Error(`Draco mesh has no attribute ${id} (${name})`);
      const Typed = globalThis[types[name] || 'Float32Array'];
      const size = attr.num_components();
      const nb = np * size * Typed.BYTES_PER_ELEMENT;
      const ptr = alloc(nb);
      dec.GetAttributeDataArrayForAllPoints(mesh, attr, D[DRACO_TYPES[Typed.name]], nb, ptr);
      const values = new Typed(D.HEAPF32.buffer, ptr, np * size).slice();
      geometry.setAttribute(name, new THREE.BufferAttribute(values, size));
    }
    const nf = mesh.num_faces();
    const ptr = alloc(nf * 12);
    dec.GetTrianglesUInt32Array(mesh, nf * 12, ptr);
    geometry.setIndex(new THREE.BufferAttribute(new Uint32Array(D.HEAPF32.buffer, ptr, nf * 3).slice(), 1));
    return geometry;
  } finally {
    ptrs.forEach((p) => D._free(p));
    D.destroy(mesh);
    D.destroy(buf);
    D.destroy(dec);
  }
}

/** The object GLTFLoader.setDRACOLoader takes (preload, decodeDracoFile). */
export const dracoAdapter = {
  preload() { return this; },
  decodeDracoFile(buffer, onLoad, ids, types, _colorSpace, onError) {
    decodeDracoGeometry(buffer, ids, types).then(onLoad, onError || ((e) => { throw e; }));
  },
};
