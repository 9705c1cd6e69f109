// The vendored Draco decoder (draco3d, player/vendor) and the mesh decode shared by members faces
// (codec/faces.js, "draco-index") and mesh (codec/rest_mesh.js): positions, faces, the generic
// input-index attribute and the surface attributes, a mesh refused when bytes follow it
// (skingim/codec/faces.py draco_decode_whole).

import { FormatError } from '../errors.js';
import { loadScript, vendorBytes } from '../vendor.js';

let dracoPromise = null;
/** Time of the Draco decode and of loading its module (once per page), for the measurements. */
export const dracoStats = { ms: 0, loadMs: 0 };

/** The vendored Draco decoder module (loaded once per page). */
export function draco() {
  if (!dracoPromise) {
    dracoPromise = (async () => {
      const t0 = performance.now();
      const DracoDecoderModule = await loadScript('vendor/draco_decoder.js', 'DracoDecoderModule');
      const wasm = await vendorBytes('vendor/draco_decoder.wasm');
      const mod = await new Promise((resolve) => DracoDecoderModule({ wasmBinary: wasm }).then((m) => resolve(m)));
      dracoStats.loadMs = performance.now() - t0;
      return mod;
    })();
  }
  return dracoPromise;
}

/**
 * Decode a Draco mesh -> {P: Float32Array (3 np) positions, Fd: Uint32Array (3 nf) faces in Draco's
 * numbering, G: Uint32Array (np) of its one-component generic attribute, or null, att: the surface
 * attributes per Draco vertex where the mesh has them: uv Float32Array (2 np, TEX_COORD), normals
 * Float32Array (3 np, NORMAL), colors Float32Array (4 np, COLOR 8 bits a channel -> [0, 1], RGB
 * given alpha 1)}. `what` names the member in errors; `check(np, nf)` throws when the counts are not
 * the stored ones (before any attribute is read back); with `generic` the generic attribute must be
 * there.
 */
export async function decodeDracoMesh(data, what, check, generic = false) {
  const D = await draco();
  const t0 = performance.now();
  const dec = new D.Decoder();
  const buf = new D.DecoderBuffer();
  const mesh = new D.Mesh();
  const malloc = [];
  const alloc = (nb) => { const p = D._malloc(nb); malloc.push(p); return p; };
  try {
    buf.Init(new Int8Array(data.buffer, data.byteOffset, data.byteLength), data.byteLength);
    const st = dec.DecodeBufferToMesh(buf, mesh);
    if (!st.ok() || mesh.ptr === 0) throw new FormatError(`${what} is corrupt: ${st.error_msg()}`);
    if (dracoHasTail(D, data)) throw new FormatError(`${what} is corrupt: bytes after the Draco mesh`);
    const np = mesh.num_points(), nf = mesh.num_faces();
    check(np, nf);
    const pid = dec.GetAttributeId(mesh, D.POSITION);
    const gid = generic ? dec.GetAttributeId(mesh, D.GENERIC) : -1;
    if (pid < 0 || (generic && gid < 0)) throw new FormatError(`${what} lacks its positions or its input-index attribute`);
    let ptr = alloc(Math.max(4, np * 12));
    dec.GetAttributeDataArrayForAllPoints(mesh, dec.GetAttribute(mesh, pid), D.DT_FLOAT32, np * 12, ptr);
    const P = new Float32Array(D.HEAPF32.buffer, ptr, np * 3).slice();
    let G = null;
    if (generic) {
      const gattr = dec.GetAttribute(mesh, gid);
      if (gattr.num_components() !== 1) throw new FormatError(`${what}: the input-index attribute is not one value per vertex`);
      ptr = alloc(Math.max(4, np * 4));
      dec.GetAttributeDataArrayForAllPoints(mesh, gattr, D.DT_UINT32, np * 4, ptr);
      G = new Uint32Array(D.HEAPU32.buffer, ptr, np).slice();
    }
    ptr = alloc(Math.max(4, nf * 12));
    dec.GetTrianglesUInt32Array(mesh, nf * 12, ptr);
    const Fd = new Uint32Array(D.HEAPU32.buffer, ptr, nf * 3).slice();
    const att = {};
    for (const [key, type, c] of [['uv', D.TEX_COORD, 2], ['normals', D.NORMAL, 3], ['colors', D.COLOR, 4]]) {
      const id = dec.GetAttributeId(mesh, type);
      if (id < 0) continue;
      const a = dec.GetAttribute(mesh, id);
      const nc = a.num_components();
      if (nc < (key === 'colors' ? 3 : c) || nc > 4) throw new FormatError(`${what}: its ${key} attribute has ${nc} components`);
      const out = new Float32Array(c * np);
      if (key === 'colors') { // uint8 channels, as the Python decoder reads them (/ 255)
        ptr = alloc(Math.max(4, np * nc));
        dec.GetAttributeDataArrayForAllPoints(mesh, a, D.DT_UINT8, np * nc, ptr);
        const raw = D.HEAPU8.subarray(ptr, ptr + np * nc);
        for (let j = 0; j < np; j++) for (let k = 0; k < 4; k++) out[4 * j + k] = k < nc ? raw[nc * j + k] / 255 : 1;
      } else {
        ptr = alloc(Math.max(4, np * nc * 4));
        dec.GetAttributeDataArrayForAllPoints(mesh, a, D.DT_FLOAT32, np * nc * 4, ptr);
        const raw = D.HEAPF32.subarray(ptr >> 2, (ptr >> 2) + np * nc);
        for (let j = 0; j < np; j++) for (let k = 0; k < c; k++) out[c * j + k] = raw[nc * j + k];
      }
      att[key] = out;
    }
    dracoStats.ms = performance.now() - t0;
    return { P, Fd, G, att };
  } finally {
    for (const p of malloc) D._free(p);
    D.destroy(mesh);
    D.destroy(buf);
    D.destroy(dec);
  }
}

/** Draco stops at the end of its mesh and ignores what follows: a mesh that still decodes without
 * its last byte had bytes after it (skingim/codec/faces.py draco_decode_whole). */
function dracoHasTail(D, data) {
  if (data.byteLength < 2) return false;
  const dec = new D.Decoder();
  const buf = new D.DecoderBuffer();
  const mesh = new D.Mesh();
  try {
    buf.Init(new Int8Array(data.buffer, data.byteOffset, data.byteLength - 1), data.byteLength - 1);
    return dec.DecodeBufferToMesh(buf, mesh).ok();
  } finally {
    D.destroy(mesh);
    D.destroy(buf);
    D.destroy(dec);
  }
}

/** The faces of a Draco mesh in the input's numbering: Draco vertex j is input vertex order[j]. */
export function renumberFaces(Fd, order, what) {
  const n = order.length;
  const F = new Uint32Array(Fd.length);
  for (let i = 0; i < Fd.length; i++) {
    if (Fd[i] >= n) throw new FormatError(`${what} refers to vertices outside the mesh`);
    F[i] = order[Fd[i]];
  }
  return F;
}

