// The surface of a vertex-domain file (manifest original.surface; skingim/codec/surface.py): UV set
// 0, the carried normals and COLOR_0 come with the mesh member (vertices.js, Draco attributes); this
// module reads member `materials` (UTF-8 JSON: the input's glTF materials, textures and samplers,
// the images as [{mimeType, member}] and the faces' materials as runs [[material, count], ...] in
// the input's face order) and turns the base colour of the material into what the renderer draws:
// baseColorFactor and the baseColorTexture's image (member image_<i>, the input file's bytes,
// decoded by the browser: createImageBitmap of a Blob with its mimeType) with its sampler.
//
// Limits: one material a file. The face runs are in the input's face order, but the faces come
// back in Draco's order (the Python decoder: canonical order), so a file whose faces use several
// materials is drawn with the first run's material and `limit` says so. The texture must use UV set
// 0 (the other sets, member uv_sets, are not read here: such a texture is not applied, `limit` says
// so). Normals are not used: the shading stays flat (dFdx / dFdy of the position), as without a
// surface.

import { get } from './manifest.js';
import { FormatError } from '../errors.js';

const MAX_JSON = 1 << 24;
// glTF sampler enums (WebGL's) and their defaults
const FILTERS = [9728, 9729, 9984, 9985, 9986, 9987];
const WRAPS = [33071, 33648, 10497];
const MIPMAPS = [9984, 9985, 9986, 9987];

function materialsDoc(data) {
  if (data.length > MAX_JSON) throw new FormatError(`member 'materials' is larger than ${MAX_JSON} bytes`);
  try {
    const doc = JSON.parse(new TextDecoder('utf-8', { fatal: true }).decode(data));
    if (!Array.isArray(doc.materials) || !Array.isArray(doc.images) || !Array.isArray(doc.face_material)) throw new TypeError('materials, images or face_material is not a list');
    return doc;
  } catch (exc) {
    throw new FormatError(`member 'materials' is malformed (${exc.name}: ${exc.message})`);
  }
}

/** The faces' material runs -> [[material, count], ...] checked against m faces and the materials. */
function checkRuns(runs, m, nMat) {
  let total = 0;
  for (const r of runs) {
    if (!Array.isArray(r) || r.length !== 2 || !Number.isInteger(r[0]) || !Number.isInteger(r[1]) || r[1] < 1 || r[0] < -1 || r[0] >= nMat) {
      throw new FormatError(`member 'materials' holds a face run ${JSON.stringify(r)} that is not [material, count]`);
    }
    total += r[1];
  }
  if (total !== m) throw new FormatError(`member 'materials' gives materials to ${total} faces of ${m}`);
  return runs;
}

/** A glTF sampler -> WebGL parameters (unknown or missing values: the glTF defaults). */
export function samplerParams(s) {
  const pick = (v, allowed, dflt) => (allowed.includes(v) ? v : dflt);
  const min = pick(s && s.minFilter, FILTERS, 9987);
  return {
    mag: pick(s && s.magFilter, [9728, 9729], 9729), min, mipmaps: MIPMAPS.includes(min),
    wrapS: pick(s && s.wrapS, WRAPS, 10497), wrapT: pick(s && s.wrapT, WRAPS, 10497),
  };
}

/** Image bytes with their mime type -> ImageBitmap (as stored: no flip, no colour conversion). */
export async function decodeImage(bytes, mimeType, what) {
  try {
    return await createImageBitmap(new Blob([bytes], { type: mimeType }), {
      imageOrientation: 'from-image', premultiplyAlpha: 'none', colorSpaceConversion: 'none',
    });
  } catch (exc) {
    throw new FormatError(`${what} (${mimeType}) cannot be decoded as an image (${exc.message || exc})`);
  }
}

/**
 * The surface the renderer draws -> null (no original.surface: the plain shading), or {uv:
 * Float32Array (2n) or null, colors: Float32Array (4n) or null, factor: [r, g, b, a] base colour
 * factor, image: ImageBitmap or null, sampler: WebGL parameters, info: what the stats show}.
 * `att` is the mesh member's attributes in input order (vertices.js), `m` the number of faces.
 */
export async function readSurface(members, manifest, att, m) {
  const sf = manifest.original && manifest.original.surface;
  if (!sf) return null;
  const uvSets = +get(manifest, 'original', 'surface', 'uv_sets');
  if ((uvSets >= 1 && !att.uv) || (sf.normals === 'carried' && !att.normals) || (sf.colors && !att.colors)) {
    throw new FormatError('the mesh member lacks the surface attributes the manifest declares');
  }
  const out = {
    uv: uvSets >= 1 ? att.uv : null, colors: sf.colors ? att.colors : null, factor: [1, 1, 1, 1],
    image: null, sampler: samplerParams(null),
    info: { uvSets, normals: sf.normals ?? null, colors: !!sf.colors, materials: 0, textured: false, imageBytes: 0, limit: null },
  };
  if (!sf.materials) return out;
  const data = members.get('materials');
  if (!data) throw new FormatError('member materials is missing');
  const doc = materialsDoc(data);
  const runs = checkRuns(doc.face_material, m, doc.materials.length);
  const images = doc.images.map((im) => {
    const name = String(im && im.member);
    if (!name.startsWith('image_') || !members.has(name)) throw new FormatError(`member 'materials' names a missing image member ${JSON.stringify(name)}`);
    return { name, mimeType: String(im.mimeType || ''), bytes: members.get(name) };
  });
  out.info.materials = doc.materials.length;
  const used = [...new Set(runs.map((r) => r[0]).filter((i) => i >= 0))];
  if (new Set(runs.map((r) => r[0])).size > 1) {
    out.info.limit = `the faces use ${used.length} materials${runs.some((r) => r[0] < 0) ? ' and none' : ''}: drawn with the first run's`;
  }
  const mi = runs.length ? runs[0][0] : -1;
  if (mi < 0) return out; // glTF's default material: white, no texture
  const mat = doc.materials[mi] || {};
  const pbr = mat.pbrMetallicRoughness || {};
  if (Array.isArray(pbr.baseColorFactor) && pbr.baseColorFactor.length === 4) out.factor = pbr.baseColorFactor.map(Number);
  const bt = pbr.baseColorTexture;
  if (!bt) return out;
  const tex = (doc.textures || [])[bt.index];
  if (!tex || !Number.isInteger(tex.source) || !images[tex.source]) throw new FormatError(`member 'materials': material ${mi}'s base colour texture ${bt.index} names no image`);
  if ((bt.texCoord || 0) !== 0) {
    out.info.limit = `material ${mi}'s base colour texture uses UV set ${bt.texCoord}: not applied (the player reads UV set 0)`;
    return out;
  }
  if (!out.uv) throw new FormatError(`member 'materials': material ${mi} has a base colour texture, the mesh no UVs`);
  const im = images[tex.source];
  out.image = await decodeImage(im.bytes, im.mimeType, `image member ${im.name}`);
  out.sampler = samplerParams(Number.isInteger(tex.sampler) ? (doc.samplers || [])[tex.sampler] : null);
  Object.assign(out.info, { textured: true, imageBytes: im.bytes.length, image: [out.image.width, out.image.height], mimeType: im.mimeType });
  return out;
}
