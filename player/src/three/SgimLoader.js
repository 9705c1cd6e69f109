// SgimLoader: a three.js loader for .sgim files, used like DRACOLoader / GLTFLoader:
//
//   import { SgimLoader } from './player/src/three/SgimLoader.js';
//   const sgim = await new SgimLoader().loadAsync('horse.sgim');
//   scene.add(sgim.mesh);                       // a THREE.Mesh (BufferGeometry, indexed)
//   renderer.setAnimationLoop((ms) => sgim.update(ms / 1000));  // or: await sgim.setFrame(k)
//
// It reuses the player's decoders (player/src: container parsing with digests, Draco rest mesh,
// vertex weights, poses, residual basis, corrections) and computes each frame on the CPU in float64,
// as skingim/codec/decoder.py does for rest domain "vertices" (the encoder's default):
//
//   v_ki = sum_s w_is (R_kb x_i + T_kb) [+ sum_j c_kj w_j B_j,i] [+ c_ki corrections]
//
// with linear blend skinning (the default with the decomposition); files with
// a geometry image (rest domain "gim", the DT video) or DQS / ORCS skinning are for the player page
// (player/index.html) and are refused with an UnsupportedError. Segments are decoded when a frame
// of theirs is first asked for (a few are kept).

import * as THREE from 'three';

import { basisInfo, decodeBasis, decodeCoefs } from '../basis.js';
import { ContainerStream } from '../container.js';
import { decodeFixes, FORMAT, FORMAT_VERSION, get } from '../decoder.js';
import { FormatError, UnsupportedError } from '../errors.js';
import { decodePoses } from '../poses.js';
import { readVertexRestPackage } from '../vertices.js';

export { FormatError, UnsupportedError };

const KEEP_SEGMENTS = 4;

export class SgimLoader extends THREE.Loader {
  /** three's Loader interface: onLoad(SgimAnimation). */
  load(url, onLoad, onProgress, onError) {
    const loader = new THREE.FileLoader(this.manager);
    loader.setPath(this.path);
    loader.setResponseType('arraybuffer');
    loader.setRequestHeader(this.requestHeader);
    loader.setWithCredentials(this.withCredentials);
    loader.load(url, (data) => {
      this.parse(data, decodeURIComponent(String(url).split('/').pop())).then(onLoad, (err) => {
        if (onError) onError(err); else console.error(err);
        this.manager.itemError(url);
      });
    }, onProgress, onError);
  }

  /** ArrayBuffer (a whole .sgim) -> Promise<SgimAnimation>. */
  async parse(buffer, name = 'animation.sgim') {
    const bytes = buffer instanceof Uint8Array ? buffer : new Uint8Array(buffer);
    const cs = new ContainerStream(name, bytes.length);
    const segments = [];
    cs.onSegment = async (h, members) => { segments[h.index] = { header: h, members }; };
    cs.begin(0);
    const CHUNK = 1 << 20;
    for (let at = 0; at < bytes.length && !cs.stopped; at += CHUNK) await cs.push(bytes.subarray(at, at + CHUNK));
    if (!cs.stopped) cs.finish();
    if (!cs.manifest) throw new FormatError(`${name}: no manifest (${cs.tailError || 'not a .sgim'})`);
    const anim = new SgimAnimation(name, cs.manifest, cs.restMembers, segments.filter(Boolean));
    await anim.init();
    return anim;
  }
}

/** A decoded .sgim: `mesh` (THREE.Mesh) whose positions follow the frames (`setFrame`, `update`). */
export class SgimAnimation {
  constructor(name, manifest, restMembers, segments) {
    this.name = name;
    this.manifest = manifest;
    this.restMembers = restMembers;
    this.rawSegments = segments;
    this.decoded = new Map();
    this.frame = -1;
  }

  async init() {
    const m = this.manifest, name = this.name;
    if (m.format !== FORMAT) throw new FormatError(`${name}: not a skingim animation stream (format ${m.format})`);
    if (m.format_version !== FORMAT_VERSION) throw new FormatError(`${name}: unsupported stream version ${m.format_version}`);
    if ((m.rest_domain ?? 'gim') !== 'vertices') {
      throw new UnsupportedError(`${name}: rest domain ${m.rest_domain ?? 'gim'} (geometry image, DT video): play it with the player page; SgimLoader reads rest domain vertices`);
    }
    this.method = get(m, 'skinning', 'method');
    if (this.method !== 'lbs') throw new UnsupportedError(`${name}: ${this.method} skinning is for the player page; SgimLoader skins with lbs (the encoder's default)`);
    this.k = +get(m, 'video', 'frames');
    this.fps = +(m.video.fps || 30);
    this.segFrames = +get(m, 'segments', 'frames');
    this.available = this.rawSegments.length ? this.rawSegments[this.rawSegments.length - 1].header.stop : 0;
    if (this.available === 0) throw new FormatError(`${name}: no whole segment in the file`);
    const rest = this.rest = await readVertexRestPackage(this.restMembers, m);
    this.n = rest.n;
    this.bones = +get(m, 'skeleton', 'bones');
    this.basis = null;
    if (m.stream.basis != null) {
      this.basis = basisInfo(m.stream.basis);
      const d = this.restMembers.get('basis');
      if (!d) throw new FormatError(`${name}: member basis is missing`);
      this.basis.fields = await decodeBasis(d, rest.order, this.basis);
    }
    this.positions = new Float64Array(3 * this.n);
    const geometry = new THREE.BufferGeometry();
    this.attribute = new THREE.BufferAttribute(new Float32Array(3 * this.n), 3);
    this.attribute.setUsage(THREE.DynamicDrawUsage);
    geometry.setAttribute('position', this.attribute);
    geometry.setIndex(new THREE.BufferAttribute(Uint32Array.from(rest.faces), 1));
    this.geometry = geometry;
    this.mesh = new THREE.Mesh(geometry, new THREE.MeshStandardMaterial({ color: 0xb8b0a8, roughness: 0.7 }));
    this.mesh.name = m.source && m.source.name ? String(m.source.name) : name;
    this.mesh.userData.sgim = this;
    await this.setFrame(0);
  }

  /** Frames the file holds whole (fewer than `k` when it was cut off). */
  get frames() { return this.available; }

  async segment(i) {
    if (this.decoded.has(i)) return this.decoded.get(i);
    const raw = this.rawSegments[i];
    if (!raw) throw new FormatError(`${this.name}: segment ${i} is not in the file`);
    const m = this.manifest, members = raw.members;
    const sm = (nm) => {
      const d = members.get(`s${i}/${nm}`);
      if (!d) throw new FormatError(`${this.name}: segment ${i} lacks member s${i}/${nm}`);
      return d;
    };
    const head = JSON.parse(new TextDecoder('utf-8', { fatal: true }).decode(sm('header')));
    const first = raw.header.first, frames = raw.header.frames;
    if (head.first !== first || head.frames !== frames) throw new FormatError(`${this.name}: segment ${i} header does not match its frames`);
    const common = { ...get(m, 'stream', 'poses') };
    delete common.member;
    const ph = { ...(head.poses || {}), ...common };
    const poses = await decodePoses(sm(get(m, 'stream', 'poses', 'member')), ph);
    if (poses.b !== this.bones || poses.k !== frames) throw new FormatError(`${this.name}: segment ${i} poses do not match the skeleton`);
    const fx = m.stream.dt_fix;
    const fixes = fx ? await decodeFixes(sm(fx.member), frames, this.n, +fx.step, (fx.prediction || 'none') === 'previous-frame') : null;
    const coefs = this.basis ? await decodeCoefs(sm(m.stream.basis.coefs || 'coefs'), frames, this.basis.m) : null;
    const seg = { first, frames, poses, fixes, coefs };
    this.decoded.set(i, seg);
    for (const j of [...this.decoded.keys()]) if (this.decoded.size > KEEP_SEGMENTS && j !== i) this.decoded.delete(j);
    return seg;
  }

  /** Float64Array (3n) positions of frame f (also left in `positions`). */
  async framePositions(f) {
    if (!(f >= 0 && f < this.available)) throw new RangeError(`${this.name}: frame ${f} outside 0:${this.available}`);
    const seg = await this.segment(Math.floor(f / this.segFrames));
    const j = f - seg.first, out = this.positions, n = this.n;
    const X = this.rest.rest, B = this.rest.bones, W = this.rest.weights, P = seg.poses.data, b = this.bones;
    const base = j * b * 16;
    {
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
    }
    if (seg.coefs) {
      const { m, fields } = this.basis;
      for (let c = 0; c < m; c++) {
        const w = seg.coefs[j * m + c];
        if (w === 0) continue;
        const off = 3 * n * c;
        for (let i = 0; i < 3 * n; i++) out[i] += w * fields[off + i];
      }
    }
    if (seg.fixes) {
      const fix = seg.fixes[j];
      for (let q = 0; q < fix.ids.length; q++) {
        const v = 3 * fix.ids[q];
        out[v] += fix.values[3 * q]; out[v + 1] += fix.values[3 * q + 1]; out[v + 2] += fix.values[3 * q + 2];
      }
    }
    return out;
  }

  /** Show frame f: the mesh's position attribute gets its positions. */
  async setFrame(f) {
    const p = await this.framePositions(f);
    this.attribute.array.set(p);
    this.attribute.needsUpdate = true;
    this.geometry.computeVertexNormals();
    this.geometry.computeBoundingSphere();
    this.geometry.computeBoundingBox();
    this.frame = f;
    return f;
  }

  /** Show the frame of time t seconds (looping); for a render loop. Resolves when shown. */
  update(t) {
    const f = Math.floor(t * this.fps) % this.available;
    if (f === this.frame || this.pending) return this.pending || Promise.resolve(this.frame);
    this.pending = this.setFrame(f).finally(() => { this.pending = null; });
    return this.pending;
  }
}
