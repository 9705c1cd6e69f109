// Replays golden .sgim files and member bytes through the player's decoder modules in node
// (tests/test_player_golden.py runs it; it compares the results with skingim.codec in Python):
//
//   node tools/replay_golden.mjs JOB.json > RESULT.json
//
// JOB: {files: [{name, path, out, dt}], members: [{name, hex, args}], truncate: {max}}.
// Per file: the container parsed (ContainerStream, digests checked), the rest stage and every
// segment decoded (codec/decoder.js), every frame computed on the CPU and written to `out` as
// float64 (frames x n x 3); `dt` a raw uint16 file of the DT video frames (frames x H x W x 3, as
// the Python decoder decoded them: node has no WebCodecs) or null. Then every member of the file
// (rest and segment, the DT video aside) is cut to each prefix length (all of them, or a dense
// sample of `max` lengths) and given to its JS decoder with the same context: each must throw a
// FormatError. Per member case (members.json): the JS decoder's output, and the same truncations.
// RESULT: {files: [{name, frames, n, faces, members, truncations}], members: [{name, value,
// truncations}]}, truncations {lengths tried, formatErrors, others: [first few other outcomes]}.

import { readFileSync, writeFileSync } from 'node:fs';
import { webcrypto } from 'node:crypto';

if (!globalThis.crypto) globalThis.crypto = webcrypto; // node 18 (Debian bookworm) lacks the global

const src = new URL('../src/', import.meta.url);
const mod = async (p) => import(new URL(p, src));
const { ContainerStream } = await mod('container.js');
const { Decoder, decodeSegment } = await mod('codec/decoder.js');
const { FormatError } = await mod('errors.js');
const { paddedSize } = await mod('video.js');
const M = {
  basis: await mod('codec/basis.js'), corrections: await mod('codec/corrections.js'), faces: await mod('codec/faces.js'),
  maps: await mod('codec/maps.js'), mask: await mod('codec/mask.js'), poses: await mod('codec/poses.js'),
  restMesh: await mod('codec/rest_mesh.js'), scales: await mod('codec/scales.js'), seam: await mod('codec/seam.js'),
  texture: await mod('codec/texture.js'), centers: await mod('codec/vertex_centers.js'),
  vertexMap: await mod('codec/vertex_map.js'), weights: await mod('codec/vertex_weights.js'),
};

const job = JSON.parse(readFileSync(process.argv[2], 'utf8'));
const MAX = job.truncate && job.truncate.max ? job.truncate.max : 400;
const hex = (h) => Uint8Array.from((h.match(/../g) || []).map((x) => parseInt(x, 16)));

/** Prefix lengths 0..n-1: all, or `MAX` of them (the first and last 64, the others evenly spread). */
function lengths(n) {
  if (n <= MAX) return Array.from({ length: n }, (_, i) => i);
  const out = new Set();
  for (let i = 0; i < Math.min(64, n); i++) { out.add(i); out.add(n - 1 - i); }
  const k = MAX - out.size;
  for (let i = 0; i < k; i++) out.add(Math.floor(64 + (i * (n - 128)) / k));
  return [...out].sort((a, b) => a - b);
}

/** Every truncation of `data` given to `decode`: how many threw a FormatError, and the others. */
async function truncations(data, decode, every = false) {
  const ls = every ? Array.from({ length: data.length }, (_, i) => i) : lengths(data.length);
  let formatErrors = 0;
  const others = [];
  for (const L of ls) {
    try {
      await decode(data.slice(0, L));
      others.push(`${L}: accepted`);
    } catch (exc) {
      if (exc instanceof FormatError) formatErrors++;
      else others.push(`${L}: ${exc.name}: ${exc.message}`);
    }
  }
  return { tried: ls.length, size: data.length, formatErrors, others: others.slice(0, 5), otherCount: others.length };
}

async function parse(bytes, name) {
  const cs = new ContainerStream(name, bytes.length);
  const segments = [];
  cs.onSegment = async (h, members) => { segments[h.index] = members; };
  cs.begin(0);
  await cs.push(bytes);
  if (!cs.stopped) cs.finish();
  if (!cs.complete) throw new Error(`${name}: not a complete file (${cs.tailError})`);
  return { cs, segments };
}

/** The rest members' decoders with the context the decoder gives them (name -> data -> value). */
function restDecoders(dec) {
  const h = dec.header, r = dec.rest, m = h.manifest;
  if (r.domain === 'vertices') {
    const o = m.original;
    return {
      mesh: (d) => M.restMesh.decodeRestMesh(d, r.n, r.faces.length / 3, o.mesh),
      weights: (d) => M.weights.decodeVertexWeights(d, r.order, +o.influences, +o.weight_bits, h.bones, o.weights, r.faces),
      centers: (d) => M.centers.decodeVertexCenters(d, r.order),
      basis: (d) => M.basis.decodeBasis(d, r.order, h.basis.m),
    };
  }
  const g = m.gim, nv = r.lin.length, vc = r.valid.subarray(0, r.cr * r.W);
  const tex = (what) => (d) => M.texture.decodeTexture(d, vc, r.cr, r.W, +g.n_seam, 3, what);
  const out = {
    mask: (d) => M.mask.decodeMask(d, r.cr, r.W),
    mcgim: tex('mcgim texture'),
    cor: tex('centers-of-rotation texture'),
    seam: (d) => M.seam.decodeSeam(d, +m.rest.strip_triangles, +m.rest.excluded_cells, r.valid),
    ism: (d) => M.maps.decodeMap(d, r.mapBits, nv, 3, 'index skinning map'),
    wsm: (d) => M.maps.decodeMap(d, r.mapBits, nv, 3, 'weight skinning map'),
  };
  if (h.connectivity === 'original') {
    const o = m.original;
    out.faces = (d) => M.faces.decodeFaces(d, String(o.face_encoding), +o.vertices, +o.faces);
    out.vertex_map = async (d) => {
      const { order } = await M.faces.decodeFaces(dec.restMembers.get('faces'), String(o.face_encoding), +o.vertices, +o.faces);
      return M.vertexMap.decodeVertexMap(d, +o.vertices, r.valid, order);
    };
  }
  return out;
}

async function replayFile(f) {
  const bytes = new Uint8Array(readFileSync(f.path));
  const { cs, segments } = await parse(bytes, f.name);
  const dec = await new Decoder(f.name, cs.manifest, cs.restMembers).open();
  const h = dec.header, n = dec.nOut;
  let dtFrames = null, dtShape = null;
  if (f.dt) {
    const [H, W] = h.video.shape;
    const [ph, pw] = paddedSize(h.video.codec, H, W);
    const raw = new Uint16Array(new Uint8Array(readFileSync(f.dt)).buffer);
    dtShape = { H, W, ph, pw, maxValue: f.dtMax };
    dtFrames = (k) => { // (H, W, 3) of frame k -> the page's layout: 3 ph x pw, planes stacked
      const out = new Uint16Array(3 * ph * pw);
      for (let y = 0; y < H; y++) for (let x = 0; x < W; x++) for (let c = 0; c < 3; c++) out[(y + c * ph) * pw + x] = raw[((k * H + y) * W + x) * 3 + c];
      return { frame: out, ph, pw, maxValue: f.dtMax };
    };
  }
  const all = new Float64Array(h.frames * 3 * n);
  const segs = [];
  for (let i = 0; i < segments.length; i++) {
    const seg = await dec.segment(i, segments[i]);
    segs.push(seg);
    for (let j = 0; j < seg.frames; j++) {
      const k = seg.first + j;
      dec.frame(seg, k, all.subarray(3 * n * k, 3 * n * (k + 1)), dtFrames ? dtFrames(k) : null);
    }
  }
  writeFileSync(f.out, new Uint8Array(all.buffer));
  const result = { name: f.name, frames: h.frames, n, faces: Array.from(dec.rest.faces), dt: dtShape, truncations: {} };
  if (f.truncate === false) return result;
  const decoders = restDecoders(dec);
  for (const [name, data] of cs.restMembers) {
    if (!decoders[name]) { result.truncations[name] = { skipped: 'no decoder' }; continue; }
    result.truncations[name] = await truncations(data, decoders[name]);
  }
  for (let i = 0; i < segments.length; i++) {
    for (const [name, data] of segments[i]) {
      if (name.endsWith(`/${h.video.member}`)) { result.truncations[name] = { skipped: 'DT video (WebCodecs, not in node)' }; continue; }
      result.truncations[name] = await truncations(data, (d) => decodeSegment(h, dec.rest, i, new Map([...segments[i]].map(([k, v]) => [k, k === name ? d : v]))));
    }
  }
  return result;
}

/** The member cases of tests/data/golden/members.json: name -> decode(bytes) -> JSON-able value. */
const CASES = {
  rest_mesh: async (d, a) => { const r = await M.restMesh.decodeRestMesh(d, a.n, a.m, a.layout); return [Array.from(r.rest), Array.from(r.faces), Array.from(r.order)]; },
  vertex_weights: async (d, a) => { const r = await M.weights.decodeVertexWeights(d, a.order, a.K, a.bits, a.bones, a.layout, Uint32Array.from(a.faces)); return [Array.from(r.bones), Array.from(r.weights)]; },
  vertex_centers: async (d, a) => Array.from(await M.centers.decodeVertexCenters(d, a.order)),
  basis: async (d, a) => Array.from(await M.basis.decodeBasis(d, a.order, a.m)),
  coefs: async (d, a) => Array.from(await M.basis.decodeCoefs(d, a.frames, a.m)),
  mask: async (d, a) => Array.from(await M.mask.decodeMask(d, a.h, a.w)),
  seam: async (d, a) => { const r = await M.seam.decodeSeam(d, a.strip, a.excluded, new Uint8Array(a.texels).fill(1)); return [Array.from(r.strip), Array.from(r.excluded)]; },
  texture: async (d, a) => { const r = await M.texture.decodeTexture(d, Uint8Array.from(a.valid), a.h, a.w, a.seam, a.channels, 'texture'); return [Array.from(r.chart), Array.from(r.seam)]; },
  maps: async (d, a) => (await M.maps.decodeMap(d, a.bits, a.rows, a.cols, 'map')).map((p) => Array.from(p)),
  scales: async (d, a) => Array.from(M.scales.decodeScales(d, a.frames)),
  corrections: async (d, a) => (await M.corrections.decodeFixes(d, a.frames, a.bound, a.step, a.temporal)).map((f) => [Array.from(f.ids), Array.from(f.values)]),
  faces: async (d, a) => Array.from((await M.faces.decodeFaces(d, a.encoding, a.n, a.m)).faces),
  vertex_map: async (d, a) => { const valid = new Uint8Array(a.texels); for (const t of a.lin) valid[t] = 1; const r = await M.vertexMap.decodeVertexMap(d, a.n, valid, a.order); return [Array.from(r.texels), Array.from(r.bary)]; },
  poses: async (d, a) => Array.from((await M.poses.decodePoses(d, a.header)).data),
};

const out = { files: [], members: [] };
for (const f of job.files) out.files.push(await replayFile(f));
for (const c of job.members) {
  const data = hex(c.hex), decode = CASES[c.kind];
  const r = { name: c.name };
  try {
    r.value = await decode(data, c.args);
  } catch (exc) {
    r.error = `${exc.name}: ${exc.message}`;
  }
  r.truncations = await truncations(data, (d) => decode(d, c.args), true); // every length
  out.members.push(r);
}
process.stdout.write(JSON.stringify(out));
