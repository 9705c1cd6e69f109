// The decoder of .sgim files (skingim/codec/decoder.py): the rest stage of the file's rest domain
// decoded once (`GimRest`: the geometry image, its skinning maps and centers, the output faces and
// vertex map; `VertexRest`: the input's rest mesh, its vertex weights and centers, the residual
// basis), each segment's small members on their own (`SegmentData`: header, poses, DT scales,
// residual-basis coefficients, corrections), and the frame loop on the CPU in float64:
//
//   rest domain "gim":      p_t = skin_t(pose_k) + (D_k(t) - 0.5) * 2 s_k [+ c_kt]   (texels)
//                           v_j = sum_c b_jc p_(t_jc) [+ c_kj]          (connectivity "original")
//   rest domain "vertices": v_j = skin_j(pose_k) [+ sum_i a_ki w_i B_ij] [+ c_kj]
//
// The page runs the same frame on the GPU (render/shaders.js) from the same rest stage and segment
// data; the CPU loop is the three.js loader's (three/SgimLoader.js) and the golden replay's in node
// (tools/replay_golden.mjs). It skins with LBS (the encoder's default); DQS and ORCS are played by
// the page. The DT frame of a segment comes from the caller (the page's WebCodecs decode,
// video.js: 3 ph x pw values, the coordinate planes stacked).

import { FormatError, UnsupportedError } from '../errors.js';
import { basisFields, decodeBasis, decodeCoefs } from './basis.js';
import { decodeFixes } from './corrections.js';
import { decodeFaces } from './faces.js';
import { get, readManifest } from './manifest.js';
import { decodeIsm, decodeMap, decodeWsm } from './maps.js';
import { decodeMask } from './mask.js';
import { decodePoses } from './poses.js';
import { decodeRestMesh } from './rest_mesh.js';
import { decodeScales } from './scales.js';
import { decodeSeam } from './seam.js';
import { decodeTexture, requantize16 } from './texture.js';
import { decodeVertexCenters, dequantize } from './vertex_centers.js';
import { decodeVertexMap } from './vertex_map.js';
import { decodeVertexWeights } from './vertex_weights.js';

function need(members, name) {
  const d = members.get(name);
  if (!d) throw new FormatError(`member ${name} is missing`);
  return d;
}

/**
 * read_rest_package: the geometry image (16-bit positions, valid texels, seam table) and the
 * skinning maps and centers, all in image layout (W x H), ready to upload as textures.
 */
export async function readRestPackage(members, h) {
  const m = h.manifest;
  const main = get(m, 'gim');
  const rp = get(m, 'rest');
  const H = +main.height, W = +main.width;
  const cr = +main.chart_rows, seamRow = +main.seam_row, nSeam = +main.n_seam;
  if (!(cr > 0 && cr < seamRow && seamRow <= H && seamRow * W + nSeam <= H * W)) {
    throw new FormatError('geometry image layout is inconsistent');
  }
  const vc = await decodeMask(need(members, 'mask'), cr, W);
  const bits = +rp.position_bits;
  const pos = await decodeTexture(need(members, 'mcgim'), vc, cr, W, nSeam, 3, 'mcgim texture');
  const valid = new Uint8Array(H * W);
  valid.set(vc);
  for (let i = 0; i < nSeam; i++) valid[seamRow * W + i] = 1;
  const Q = new Uint16Array(H * W * 4); // RGBA16UI: 16-bit positions, alpha = valid
  for (let t = 0; t < cr * W; t++) {
    if (!valid[t]) continue;
    for (let c = 0; c < 3; c++) Q[4 * t + c] = requantize16(pos.chart[3 * t + c], bits);
    Q[4 * t + 3] = 65535;
  }
  for (let i = 0; i < nSeam; i++) {
    const t = seamRow * W + i;
    for (let c = 0; c < 3; c++) Q[4 * t + c] = requantize16(pos.seam[3 * i + c], bits);
    Q[4 * t + 3] = 65535;
  }
  const lin = [];
  for (let t = 0; t < H * W; t++) if (valid[t]) lin.push(t);
  const nv = lin.length;
  let seam = { strip: new Int32Array(0), excluded: new Int32Array(0) };
  if (get(m, 'members').includes('seam')) seam = await decodeSeam(need(members, 'seam'), +rp.strip_triangles, +rp.excluded_cells, valid);
  const mb = +get(m, 'skinning', 'map_bits');
  const ism = await decodeMap(need(members, 'ism'), mb, nv, 3, 'index skinning map');
  const wsm = await decodeMap(need(members, 'wsm'), mb, nv, 3, 'weight skinning map');
  const toImage = (planes) => {
    const img = new Uint16Array(H * W * 4);
    for (let i = 0; i < nv; i++) for (let c = 0; c < 3; c++) img[4 * lin[i] + c] = planes[c][i];
    return img;
  };
  let cor = null;
  if (members.has('cor')) {
    const ct = await decodeTexture(members.get('cor'), vc, cr, W, nSeam, 3, 'centers-of-rotation texture');
    cor = new Uint16Array(H * W * 4);
    for (let t = 0; t < cr * W; t++) for (let c = 0; c < 3; c++) cor[4 * t + c] = ct.chart[3 * t + c];
    for (let i = 0; i < nSeam; i++) for (let c = 0; c < 3; c++) cor[4 * (seamRow * W + i) + c] = ct.seam[3 * i + c];
  }
  return {
    W, H, cr, valid, lin: Int32Array.from(lin), Q, strip: seam.strip, excluded: seam.excluded, offset: h.offset, size: h.size,
    ismPlanes: ism, wsmPlanes: wsm, ism: toImage(ism), wsm: toImage(wsm), cor, mapBits: mb,
  };
}

/** GeometryImage.faces: the reconstruction's triangles over vertex ids (texel order). */
export function gimFaces(g) {
  const { W, cr, valid, Q, offset, size, strip, excluded } = g;
  const vid = new Int32Array(W * g.H).fill(-1);
  g.lin.forEach((t, i) => { vid[t] = i; });
  const ex = new Set(excluded);
  const P = (t, c) => (Q[4 * t + c] / 65535) * size[c] + offset[c];
  const d2 = (s, t) => {
    let s2 = 0;
    for (let c = 0; c < 3; c++) { const d = P(s, c) - P(t, c); s2 += d * d; }
    return s2;
  };
  const t1 = [], t2 = [];
  for (let y = 0; y < cr - 1; y++) {
    for (let x = 0; x < W - 1; x++) {
      const a = y * W + x;
      if (!(valid[a] && valid[a + 1] && valid[a + W] && valid[a + W + 1]) || ex.has(a)) continue;
      const b = a + 1, c = a + W + 1, d = a + W;
      if (Math.sqrt(d2(a, c)) <= Math.sqrt(d2(b, d))) { t1.push(a, b, c); t2.push(a, c, d); }
      else { t1.push(a, b, d); t2.push(b, c, d); }
    }
  }
  const all = t1.concat(t2, Array.from(strip));
  const F = new Uint32Array(all.length);
  for (let i = 0; i < all.length; i++) F[i] = vid[all[i]];
  return F;
}

/** Linear blend skinning of n points (rest X, 4 bones and weights each) by one frame's poses
 * (decodePoses layout: 16 floats a bone, rows [R | T]) -> out (3n), float64. */
function blendAffine(X, B, W, n, P, base, out) {
  for (let i = 0; i < n; i++) {
    const x = X[3 * i], y = X[3 * i + 1], z = X[3 * i + 2];
    let px = 0, py = 0, pz = 0;
    for (let s = 0; s < 4; s++) {
      const w = W[4 * i + s];
      if (w === 0) continue;
      const o = base + 16 * B[4 * i + s];
      px += w * (P[o] * x + P[o + 1] * y + P[o + 2] * z + P[o + 3]);
      py += w * (P[o + 4] * x + P[o + 5] * y + P[o + 6] * z + P[o + 7]);
      pz += w * (P[o + 8] * x + P[o + 9] * y + P[o + 10] * z + P[o + 11]);
    }
    out[3 * i] = px; out[3 * i + 1] = py; out[3 * i + 2] = pz;
  }
  return out;
}

/** Adds a frame's corrections {ids, values} to positions Y (3 per id). */
function addFix(Y, fix) {
  for (let q = 0; q < fix.ids.length; q++) {
    const v = 3 * fix.ids[q];
    Y[v] += fix.values[3 * q]; Y[v + 1] += fix.values[3 * q + 1]; Y[v + 2] += fix.values[3 * q + 2];
  }
}

/**
 * Rest domain "vertices" (decoder.py `_open_vertices`): the input's rest mesh (`mesh`), its
 * vertex weights (`weights`) and, with ORCS, centers (`centers`), all in the input's vertex order,
 * and the residual basis (`basis`) scaled; no geometry image, no video, no vertex map.
 */
export class VertexRest {
  static async open(members, h) {
    const r = new VertexRest();
    const o = get(h.manifest, 'original');
    const n = +get(o, 'vertices'), nf = +get(o, 'faces');
    Object.assign(r, await decodeRestMesh(need(members, 'mesh'), n, nf, o.mesh));
    const w = await decodeVertexWeights(need(members, 'weights'), r.order, +o.influences, +o.weight_bits, h.bones, o.weights, r.faces);
    r.bones = w.bones;
    r.weights = w.weights;
    r.centers = h.method === 'orcs' ? dequantize(await decodeVertexCenters(need(members, 'centers'), r.order), h.offset, h.size) : null;
    r.basis = h.basis ? basisFields(await decodeBasis(need(members, h.basis.member), r.order, h.basis.m), h.basis.scales) : null;
    Object.assign(r, { domain: 'vertices', n, nOut: n, offset: h.offset, size: h.size });
    return r;
  }

  /** The id range of the corrections (output vertices). */
  fixBound() { return this.n; }

  /** Frame j of segment `seg` -> out (3n) float64. */
  frame(seg, j, out) {
    blendAffine(this.rest, this.bones, this.weights, this.n, seg.poses.data, 16 * seg.poses.b * j, out);
    if (seg.coefs) {
      const m = seg.coefs.length / seg.frames, n3 = 3 * this.n;
      for (let c = 0; c < m; c++) {
        const w = seg.coefs[j * m + c];
        if (w === 0) continue;
        for (let i = 0; i < n3; i++) out[i] += w * this.basis[n3 * c + i];
      }
    }
    if (seg.fixes) addFix(out, seg.fixes[j]);
    return out;
  }
}

/**
 * Rest domain "gim" (decoder.py `_open_gim`): the geometry image (`mask`, `mcgim`, `seam`), its
 * skinning maps (`ism`, `wsm`) and centers (`cor`), then the output mesh: the input's faces and
 * vertex map with connectivity "original" (`faces`, `vertex_map`), else the reconstruction's faces
 * over the valid texels. `mesh` is {n output vertices, texels (3 image texels a vertex), bary (3
 * coefficients a vertex), faces, original}.
 */
export class GimRest {
  static async open(members, h) {
    const r = new GimRest();
    Object.assign(r, await readRestPackage(members, h), { domain: 'gim' });
    const idx = r.idx = decodeIsm(r.ismPlanes, r.mapBits);
    for (let i = 0; i < idx.length; i++) if (idx[i] >= h.bones) throw new FormatError('index skinning map refers to a bone beyond the skeleton');
    r.w = decodeWsm(r.wsmPlanes, r.mapBits);
    if (h.method === 'orcs' && !r.cor) throw new FormatError('the centers-of-rotation texture is missing');
    if (h.connectivity === 'original') {
      const o = get(h.manifest, 'original');
      const n = +o.vertices;
      const { faces, order } = await decodeFaces(need(members, 'faces'), String(o.face_encoding), n, +o.faces);
      const vm = await decodeVertexMap(need(members, 'vertex_map'), n, r.valid, order);
      r.mesh = { n, texels: vm.texels, bary: vm.bary, faces, original: true };
    } else {
      const nv = r.lin.length;
      const texels = new Int32Array(3 * nv);
      const bary = new Float32Array(3 * nv);
      for (let i = 0; i < nv; i++) { texels.fill(r.lin[i], 3 * i, 3 * i + 3); bary[3 * i] = 1; }
      r.mesh = { n: nv, texels, bary, faces: gimFaces(r), original: false };
    }
    r.nOut = r.mesh.n;
    r.faces = r.mesh.faces;
    return r;
  }

  /** The id range of the corrections: valid texels (lin order) or output vertices. */
  fixBound(domain) { return domain === 'vertex' ? this.mesh.n : this.lin.length; }

  /** The rest positions of the valid texels (3 nv, float64, lin order), computed once. */
  texelRest() {
    if (!this.X) {
      const { lin, Q, offset, size } = this;
      this.X = new Float64Array(3 * lin.length);
      for (let i = 0; i < lin.length; i++) for (let c = 0; c < 3; c++) this.X[3 * i + c] = (Q[4 * lin[i] + c] / 65535) * size[c] + offset[c];
      this.vid = new Int32Array(this.W * this.H).fill(-1);
      lin.forEach((t, i) => { this.vid[t] = i; });
    }
    return this.X;
  }

  /**
   * Frame j of segment `seg` -> out (3 nOut) float64; `dt` {frame: Uint16Array (3 ph x pw), ph,
   * pw, maxValue} or null (no DT video in the file: dt false).
   */
  frame(seg, j, out, dt = null, fixDomain = null) {
    const X = this.texelRest(), nv = this.lin.length;
    const Y = blendAffine(X, this.idx, this.w, nv, seg.poses.data, 16 * seg.poses.b * j, new Float64Array(3 * nv));
    if (dt) {
      const { frame, ph, pw, maxValue } = dt, W = this.W;
      for (let i = 0; i < nv; i++) {
        const t = this.lin[i], x = t % W, y = (t - x) / W;
        for (let c = 0; c < 3; c++) Y[3 * i + c] += (frame[(y + c * ph) * pw + x] / maxValue - 0.5) * (2 * seg.scales[3 * j + c]);
      }
    }
    const fix = seg.fixes ? seg.fixes[j] : null;
    if (fix && fixDomain === 'texel') addFix(Y, fix);
    const { texels, bary, n } = this.mesh;
    for (let v = 0; v < n; v++) {
      let px = 0, py = 0, pz = 0;
      for (let c = 0; c < 3; c++) {
        const b = bary[3 * v + c];
        if (b === 0) continue;
        const i = 3 * this.vid[texels[3 * v + c]];
        px += b * Y[i]; py += b * Y[i + 1]; pz += b * Y[i + 2];
      }
      out[3 * v] = px; out[3 * v + 1] = py; out[3 * v + 2] = pz;
    }
    if (fix && fixDomain === 'vertex') addFix(out, fix);
    return out;
  }
}

/**
 * _SegmentData: segment i's small members (Map name -> bytes, `s<i>/<name>`) decoded -> {index,
 * first, frames, poses (decodePoses), scales (Float32Array 3 a frame, zeros without a DT video),
 * fixes (per frame {ids, values}; ids in the correction domain's numbering: lin order for texels)
 * or null, coefs (Float64Array frames x m) or null}.
 */
export async function decodeSegment(h, rest, i, members) {
  const sm = (n) => {
    const d = members.get(`s${i}/${n}`);
    if (!d) throw new FormatError(`segment ${i} lacks member s${i}/${n}`);
    return d;
  };
  const want = h.segMembers.map((n) => `s${i}/${n}`);
  if (want.join() !== [...members.keys()].join()) throw new FormatError(`segment ${i} holds members ${[...members.keys()]}, expected ${want}`);
  let head;
  try {
    head = JSON.parse(new TextDecoder('utf-8', { fatal: true }).decode(sm('header')));
  } catch (exc) {
    throw new FormatError(`segment ${i} header is not JSON (${exc.message})`);
  }
  const first = i * h.segFrames, frames = Math.min(h.segFrames, h.frames - first);
  if (!head || head.first !== first || head.frames !== frames) throw new FormatError(`segment ${i} header does not match frames ${first}:${first + frames}`);
  // the segment's own pose fields, then those common to every segment (the manifest's win:
  // mode, bits, bones, centers)
  const ph = { ...(head.poses || {}), ...h.poses };
  if (ph.frames !== frames || ph.bones !== h.bones) throw new FormatError(`segment ${i} poses are ${ph.frames} frames of ${ph.bones} bones, expected ${frames} of ${h.bones}`);
  const poses = await decodePoses(sm(h.posesMember), ph);
  const scales = h.segMembers.includes('dt_scales') ? decodeScales(sm(get(h.manifest, 'stream', 'dt_scales', 'member')), frames) : new Float32Array(3 * frames);
  const fixes = h.fix ? await decodeFixes(sm(h.fix.member), frames, rest.fixBound(h.fix.domain), h.fix.step, h.fix.temporal) : null;
  const coefs = h.basis ? await decodeCoefs(sm(h.basis.coefs), frames, h.basis.m) : null;
  return { index: i, first, frames, poses, scales, fixes, coefs };
}

/**
 * Decoder: a file's manifest and rest members -> `open()` decodes the rest stage of its domain;
 * `segment(i, members)` a segment's data; `frame(seg, f, out, dt)` frame f (a frame of seg) on the
 * CPU. `name` prefixes the messages.
 */
export class Decoder {
  constructor(name, manifest, restMembers) {
    this.name = name;
    this.restMembers = restMembers;
    try {
      this.header = readManifest(manifest);
    } catch (err) {
      throw this.wrap(err);
    }
  }

  wrap(err) {
    if ((err instanceof FormatError || err instanceof UnsupportedError) && !err.message.startsWith(this.name)) {
      return new err.constructor(`${this.name}: ${err.message}`);
    }
    return err;
  }

  async open() {
    const h = this.header;
    try {
      this.rest = await (h.restDomain === 'vertices' ? VertexRest : GimRest).open(this.restMembers, h);
    } catch (err) {
      throw this.wrap(err);
    }
    this.nOut = this.rest.nOut;
    return this;
  }

  async segment(i, members) {
    try {
      return await decodeSegment(this.header, this.rest, i, members);
    } catch (err) {
      throw this.wrap(err);
    }
  }

  /** Frame f (within `seg`) -> out (Float64Array 3 nOut); `dt` the segment's DT frame (GimRest.frame). */
  frame(seg, f, out = new Float64Array(3 * this.nOut), dt = null) {
    if (this.header.method !== 'lbs') throw new UnsupportedError(`${this.name}: the CPU frame loop skins with lbs; ${this.header.method} files play in the page (GPU)`);
    if (this.header.dt && this.rest.domain === 'gim' && !dt) throw new FormatError(`${this.name}: frame ${f} needs its DT video frame`);
    return this.rest.frame(seg, f - seg.first, out, this.header.dt ? dt : null, this.header.fix && this.header.fix.domain);
  }
}
