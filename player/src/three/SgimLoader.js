// SgimLoader: a three.js loader for .sgim files, used like DRACOLoader / GLTFLoader:
//
//   import { SgimLoader } from './player/src/three/SgimLoader.js';
//   const sgim = await new SgimLoader().loadAsync('horse.sgim');
//   scene.add(sgim.mesh);                       // a THREE.Mesh (BufferGeometry, indexed)
//   renderer.setAnimationLoop((ms) => sgim.update(ms / 1000));  // or: await sgim.setFrame(k)
//
// It reuses the player's decoder (player/src/codec/decoder.js: container parsing with digests, the
// rest stage, each segment's data) and its CPU frame loop in float64, as skingim/codec/decoder.py
// does for rest domain "vertices" (the encoder's default):
//
//   v_ki = sum_s w_is (R_kb x_i + T_kb) [+ sum_j c_kj w_j B_j,i] [+ c_ki corrections]
//
// with linear blend skinning (the default with the decomposition); files with
// a geometry image (rest domain "gim", the DT video) or DQS / ORCS skinning are for the player page
// (player/index.html) and are refused with an UnsupportedError. Segments are decoded when a frame
// of theirs is first asked for (a few are kept).

import * as THREE from 'three';

import { ContainerStream } from '../container.js';
import { Decoder } from '../codec/decoder.js';
import { FormatError, UnsupportedError } from '../errors.js';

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
    const name = this.name;
    const dec = this.decoder = new Decoder(name, this.manifest, this.restMembers);
    const h = dec.header;
    if (h.restDomain !== 'vertices') {
      throw new UnsupportedError(`${name}: rest domain ${h.restDomain} (geometry image, DT video): play it with the player page; SgimLoader reads rest domain vertices`);
    }
    this.method = h.method;
    if (this.method !== 'lbs') throw new UnsupportedError(`${name}: ${this.method} skinning is for the player page; SgimLoader skins with lbs (the encoder's default)`);
    this.k = h.frames;
    this.fps = h.fps;
    this.segFrames = h.segFrames;
    this.available = this.rawSegments.length ? this.rawSegments[this.rawSegments.length - 1].header.stop : 0;
    if (this.available === 0) throw new FormatError(`${name}: no whole segment in the file`);
    await dec.open();
    const rest = this.rest = dec.rest;
    this.n = rest.n;
    this.bones = h.bones;
    this.positions = new Float64Array(3 * this.n);
    const geometry = new THREE.BufferGeometry();
    this.attribute = new THREE.BufferAttribute(new Float32Array(3 * this.n), 3);
    this.attribute.setUsage(THREE.DynamicDrawUsage);
    geometry.setAttribute('position', this.attribute);
    geometry.setIndex(new THREE.BufferAttribute(Uint32Array.from(rest.faces), 1));
    this.geometry = geometry;
    this.mesh = new THREE.Mesh(geometry, new THREE.MeshStandardMaterial({ color: 0xb8b0a8, roughness: 0.7 }));
    this.mesh.name = this.manifest.source && this.manifest.source.name ? String(this.manifest.source.name) : name;
    this.mesh.userData.sgim = this;
    await this.setFrame(0);
  }

  /** Frames the file holds whole (fewer than `k` when it was cut off). */
  get frames() { return this.available; }

  async segment(i) {
    if (this.decoded.has(i)) return this.decoded.get(i);
    const raw = this.rawSegments[i];
    if (!raw) throw new FormatError(`${this.name}: segment ${i} is not in the file`);
    const seg = await this.decoder.segment(i, raw.members);
    if (seg.poses.b !== this.bones || seg.poses.k !== seg.frames) throw new FormatError(`${this.name}: segment ${i} poses do not match the skeleton`);
    this.decoded.set(i, seg);
    for (const j of [...this.decoded.keys()]) if (this.decoded.size > KEEP_SEGMENTS && j !== i) this.decoded.delete(j);
    return seg;
  }

  /** Float64Array (3n) positions of frame f (also left in `positions`). */
  async framePositions(f) {
    if (!(f >= 0 && f < this.available)) throw new RangeError(`${this.name}: frame ${f} outside 0:${this.available}`);
    const seg = await this.segment(Math.floor(f / this.segFrames));
    return this.decoder.frame(seg, f, this.positions);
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
