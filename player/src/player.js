// The player: streams one .sgim (URL or dropped file) through the container parser, decodes the
// rest package as soon as it has arrived and verified, then each segment (poses, DT scales,
// corrections, its own DT video) as it arrives, and plays once segment 0 is decoded. A seek to a
// segment not yet received fetches it by HTTP range request (`fetchSegment`); a file cut off inside
// its segments plays its whole segments and says the rest is missing. Per frame the CPU only uploads
// the pose, the DT frame and the correction set (Renderer.uploadFrame); the vertex shader does
// Algorithm 1.
//
// For tests and measurements the page exposes `window.skingim` (state, error, stats, and
// `readback(frame)`: the positions the vertex shader computed for that frame).

import { basisInfo, decodeBasis, decodeCoefs, denseFix } from './basis.js';
import { xzStats } from './bytes.js';
import { decodeFaces, decodeVertexMap, dracoStats } from './connectivity.js';
import { ContainerStream, parseSegmentHeader, SEGM_SIZE } from './container.js';
import { decodeFixes, FORMAT, FORMAT_VERSION, get, gimFaces, readRestPackage } from './decoder.js';
import { FormatError, UnsupportedError } from './errors.js';
import { decodeIsm, checkWsm } from './maps.js';
import { lookAt, multiply, perspective } from './mat4.js';
import { decodePoses } from './poses.js';
import { Renderer } from './renderer.js';
import { Source } from './source.js';
import { decodeImage, readSurface, samplerParams } from './surface.js';
import { readVertexRestPackage } from './vertices.js';
import { checkCodec, DTVideo } from './video.js';

const $ = (id) => document.getElementById(id);

class Player {
  constructor() {
    this.canvas = $('view');
    this.api = { state: 'idle', error: null, stats: {}, log: [] };
    window.skingim = this.api;
    this.playing = false;
    this.frame = 0;
    this.az = 0.6;
    this.el = 0.25;
    this.dist = 2.2;
    this.cpuMs = [];
    this.bindUI();
  }

  message(text, kind = 'info') {
    const m = $('message');
    m.textContent = text;
    m.className = kind;
    m.hidden = !text;
  }

  fail(err) {
    const known = err instanceof FormatError || err instanceof UnsupportedError;
    const text = known ? err.message : `${this.name}: ${err.message || err}`;
    this.api.state = 'error';
    this.api.error = text;
    this.playing = false;
    this.message(known ? `Cannot play ${text}` : `Player error: ${text}`, 'error');
    console.error(err);
  }

  // ----------------------------------------------------------------------------------------------
  // loading

  async open(source) {
    this.reset();
    const t0 = performance.now();
    this.t0 = t0;
    this.name = typeof source === 'string' ? decodeURIComponent(source.split('/').pop()) : source.name;
    $('title').textContent = this.name;
    this.api.state = 'loading';
    this.message(`Loading ${this.name} ...`);
    const token = this.token = {};
    try {
      this.source = new Source(source, this.name);
      this.cs = new ContainerStream(this.name, this.source.size);
      this.cs.onRest = () => { this.restPromise = this.decodeRest(); this.restPromise.catch(() => {}); };
      this.cs.onSegment = (h, members) => this.onSegment(h, members);
      this.startStream(0);
      await this.waitFor(() => this.decoded.has(0) || (this.cs.stopped && this.cs.segments.every((s) => !s.verified)));
      if (token !== this.token) return;
      if (!this.decoded.has(0)) {
        throw new FormatError(`${this.name}: truncated file: not one whole segment (${this.cs.tailError})`);
      }
      const st = this.api.stats;
      st.readyMs = performance.now() - t0;
      st.startBytes = this.cs.received;
      st.restPackageMs = this.restMs;
      st.xzMs = xzStats.ms;
      st.xzBytesIn = xzStats.bytesIn;
      st.xzBytesOut = xzStats.bytesOut;
      st.dracoMs = dracoStats.ms;
      st.dracoLoadMs = dracoStats.loadMs;
      st.digests = this.cs.digests;
      this.ready();
    } catch (err) {
      this.fail(this.wrap(err));
    }
  }

  /** Resolves when cond() holds (re-checked after every stream event); rejects on a load error. */
  waitFor(cond) {
    return new Promise((resolve, reject) => {
      const check = () => {
        if (this.error) { reject(this.error); return true; }
        if (cond()) { resolve(); return true; }
        return false;
      };
      if (check()) return;
      this.waiters.push(check);
    });
  }

  wake() {
    this.waiters = this.waiters.filter((c) => !c());
  }

  /**
   * Stream the file from `offset` (0, or a segment header found by hopping) to its end, one request
   * at a time: a seek aborts the current one and starts another at the segment it needs.
   */
  startStream(offset) {
    if (this.abort) this.abort.abort();
    const ac = this.abort = new AbortController();
    const cs = this.cs;
    const st = this.api.stats;
    this.streaming = true;
    const run = async () => {
      const reader = await this.source.stream(offset, ac.signal);
      cs.fileSize = this.source.size;
      cs.begin(offset);
      st.rangeRequests = this.source.requests;
      for (;;) {
        const { done, value } = await reader.read();
        if (ac.signal.aborted) return;
        if (done) break;
        await cs.push(value);
        st.bytes = cs.received;
        if (cs.restEnd !== null && st.restBytes === undefined) {
          st.restBytes = cs.restEnd;
          st.restAtMs = performance.now() - this.t0;
        }
        this.wake();
        if (cs.stopped) { ac.abort(); break; }
      }
      if (!cs.stopped) cs.finish();
      if (ac.signal.aborted && !cs.stopped) return;
      this.streaming = false;
      st.downloadMs = performance.now() - this.t0;
      this.ended();
      this.wake();
    };
    run().catch((err) => {
      if (ac.signal.aborted && err.name === 'AbortError') return;
      if (!this.error) this.error = this.wrap(err);
      this.wake();
      if (this.api.state === 'ready') this.fail(this.error);
    });
  }

  /** The current stream reached the end record or the cut. */
  ended() {
    const cs = this.cs;
    if (cs.complete) {
      const n = +get(this.manifest, 'segments', 'count');
      if (cs.segmentCount !== n) this.error = new FormatError(`${this.name}: ${cs.segmentCount} segments, the manifest declares ${n}`);
      return;
    }
    // cut off: the whole segments before the cut play; say what is missing
    const whole = cs.segments.filter((s) => s.start + SEGM_SIZE + s.body <= (this.source.size ?? Infinity));
    this.available = whole.length ? whole[whole.length - 1].stop : 0;
    this.api.stats.truncated = true;
    this.api.availableFrames = this.available;
    this.truncation = `${this.name} is cut off: ${cs.tailError}. Frames 0-${this.available - 1} of ${this.k} play; the rest of the file is missing.`;
    if (this.api.state === 'ready') this.message(this.truncation, 'warn');
  }

  reset() {
    if (this.abort) this.abort.abort();
    this.abort = null;
    this.playing = false;
    this.error = null;
    this.restPromise = null;
    this.decoded = new Map(); // segment index -> {first, frames, poses, scales, fixes, coefs, video}
    this.basis = null; // the residual basis {m, scales, fields, ids} (vertex-domain rest package)
    this.surface = null; // what surface.readSurface gives (vertex-domain rest package)
    this.pendingSeg = new Map(); // segment index -> promise of its decode
    this.rawSeg = new Map(); // segment index -> members (kept: a few hundred bytes a frame)
    this.waiters = [];
    this.available = null;
    this.truncation = null;
    this.cpuMs = [];
    Object.assign(xzStats, { ms: 0, calls: 0, bytesIn: 0, bytesOut: 0 });
    this.api.state = 'idle';
    this.api.error = null;
    this.api.stats = {};
    this.api.availableFrames = null;
    if (!this.renderer) {
      try {
        // ?aa=0 turns multisampling off (software GL rasterizes several times faster without it)
        this.renderer = new Renderer(this.canvas, new URLSearchParams(location.search).get('aa') !== '0');
      } catch (err) {
        this.fail(new UnsupportedError(err.message));
        throw err;
      }
    }
  }

  wrap(err) {
    if (err instanceof FormatError && !err.message.startsWith(this.name)) return new FormatError(`${this.name}: ${err.message}`);
    if (err instanceof UnsupportedError && !err.message.startsWith(this.name)) return new UnsupportedError(`${this.name}: ${err.message}`);
    return err;
  }

  checkManifest(m) {
    if (m.format !== FORMAT) throw new FormatError(`not a skingim animation stream (format ${m.format})`);
    if (m.format_version !== FORMAT_VERSION) {
      const old = m.format_version === 2 ? ' (version 2 streams are not segmented; encode the source again)' : '';
      throw new FormatError(`unsupported stream version ${m.format_version} (this player reads ${FORMAT_VERSION})${old}`);
    }
    const sk = get(m, 'skinning');
    if (!['lbs', 'dqs', 'orcs'].includes(sk.method)) throw new FormatError(`unknown skinning method ${sk.method}`);
    if (sk.method === 'orcs' && sk.centers !== 'texture') {
      throw new UnsupportedError('ORCS centers recomputed by the decoder (--centers recompute) are not supported by the player; encode with --centers texture');
    }
    const conn = m.connectivity || 'gim';
    if (!['gim', 'original'].includes(conn)) throw new FormatError(`unknown connectivity ${conn}`);
    const rd = m.rest_domain ?? 'gim';
    if (!['gim', 'vertices'].includes(rd)) throw new FormatError(`unknown rest domain ${rd}`);
    if (rd === 'vertices' && conn !== 'original') throw new FormatError('a vertex-domain rest package needs connectivity original');
    if (rd === 'vertices' && m.dt !== false) throw new FormatError('a vertex-domain rest package has no DT video, but the manifest asks for one');
    this.restDomain = rd;
    const F = +get(m, 'segments', 'frames'), n = +get(m, 'segments', 'count'), k = +get(m, 'video', 'frames');
    if (!(F >= 1) || n !== Math.ceil(k / F)) throw new FormatError(`manifest segments (${n} of ${F} frames) do not cover the ${k} frames`);
    this.useDT = m.dt !== false;
    if (this.useDT) checkCodec(get(m, 'video', 'codec'));
  }

  async decodeRest() {
    const t0 = performance.now();
    this.api.stats.restStartAtBytes = this.cs.received;
    try {
      const m = this.manifest = this.cs.manifest;
      this.checkManifest(m);
      this.k = +m.video.frames;
      this.segFrames = +m.segments.frames;
      const b = +get(m, 'skeleton', 'bones');
      const conn = m.connectivity || 'gim';
      let rest, mesh;
      if (this.restDomain === 'vertices') {
        // the input mesh itself: rest positions, faces and influences per vertex (no geometry image)
        rest = await readVertexRestPackage(this.cs.restMembers, m);
        mesh = { n: rest.n, faces: rest.faces, original: true };
        // UVs, colours and the base colour texture of original.surface (null without one)
        this.surface = await readSurface(this.cs.restMembers, m, rest.att, +get(m, 'original', 'faces'));
        if (this.surface) this.api.stats.surface = this.surface.info;
        if (m.stream.basis != null) { // the residual basis: a dense correction set per frame
          this.basis = basisInfo(m.stream.basis);
          const d = this.cs.restMembers.get('basis');
          if (!d) throw new FormatError('member basis is missing');
          this.basis.fields = await decodeBasis(d, rest.order, this.basis);
          this.basis.ids = Int32Array.from({ length: rest.n }, (_, i) => i);
        }
      } else {
        rest = await readRestPackage(this.cs.restMembers, m);
        const idx = decodeIsm(rest.ismPlanes, rest.mapBits);
        for (let i = 0; i < idx.length; i++) if (idx[i] >= b) throw new FormatError('index skinning map refers to a bone beyond the skeleton');
        checkWsm(rest.wsmPlanes, rest.mapBits);
        if (m.skinning.method === 'orcs' && !rest.cor) throw new FormatError('the centers-of-rotation texture is missing');
        if (conn === 'original') {
          const o = get(m, 'original');
          const n = +o.vertices;
          const { faces, order } = await decodeFaces(this.cs.restMembers.get('faces'), String(o.face_encoding), n, +o.faces);
          const vm = await decodeVertexMap(this.cs.restMembers.get('vertex_map'), n, rest.valid, order);
          mesh = { n, texels: vm.texels, bary: vm.bary, faces, original: true };
        } else {
          const nv = rest.lin.length;
          const texels = new Int32Array(3 * nv);
          const bary = new Float32Array(3 * nv);
          for (let i = 0; i < nv; i++) { texels.fill(rest.lin[i], 3 * i, 3 * i + 3); bary[3 * i] = 1; }
          mesh = { n: nv, texels, bary, faces: gimFaces(rest), original: false };
        }
      }
      this.rest = rest;
      this.mesh = mesh;
      this.bones = b;
      this.nOut = mesh.n;
      const fx = m.stream.dt_fix;
      if (fx && !['texel', 'vertex'].includes(fx.domain || 'texel')) throw new FormatError(`unknown correction domain ${fx.domain}`);
      if (fx && this.restDomain === 'vertices' && fx.domain !== 'vertex') throw new FormatError('a vertex-domain rest package needs vertex-domain corrections');
      if (fx && !['none', 'previous-frame'].includes(fx.prediction || 'none')) throw new FormatError(`unknown correction prediction ${fx.prediction}`);
      const v = this.useDT ? new DTVideo(m.video.codec, m.video.shape, 0) : null;
      const ts = performance.now();
      this.renderer.setup(rest, mesh, {
        method: m.skinning.method, bones: b,
        video: v ? { pw: v.pw, ph: v.ph, maxValue: v.maxValue } : null,
        fix: fx || this.basis ? { domain: fx ? fx.domain || 'texel' : 'vertex' } : null,
      }, this.surface);
      this.api.stats.gpuSetupMs = performance.now() - ts;
      this.restMs = performance.now() - t0;
      this.api.stats.restReadyAtMs = performance.now() - this.t0;
      this.api.stats.restReadyAtBytes = this.cs.received;
    } catch (err) {
      const e = this.wrap(err);
      if (!this.error) this.error = e;
      this.wake();
      throw e;
    }
  }

  /** A segment arrived and verified: keep its bytes; decode it if nothing is decoded ahead of it. */
  async onSegment(h, members) {
    this.rawSeg.set(h.index, members);
    try {
      await this.restPromise;
    } catch {
      return;
    }
    // decode what the playback needs next (segment 0 first, then the one after the shown frame)
    const want = this.api.state === 'ready' ? this.segOf(this.frame) : 0;
    if (h.index === want || h.index === want + 1 || this.pendingSeg.size === 0) {
      this.segment(h.index).catch((e) => {
        if (this.api.state === 'ready' || this.error) return; // a later seek shows it
        this.error = this.wrap(e);
        this.wake();
      });
    }
    this.wake();
  }

  segOf(f) {
    return Math.floor(f / this.segFrames);
  }

  /**
   * Decoded segment i (skingim/codec/decoder.py _SegmentData plus its video): from the bytes kept,
   * or fetched first (hopping over the segment headers by range requests, then streaming from it).
   * At most a few decoded segments are kept (their DT frames are the large part).
   */
  segment(i) {
    if (this.decoded.has(i)) return Promise.resolve(this.decoded.get(i));
    if (this.pendingSeg.has(i)) return this.pendingSeg.get(i);
    const p = (async () => {
      if (!this.rawSeg.has(i)) await this.fetchSegment(i);
      const d = await this.decodeSegment(i, this.rawSeg.get(i));
      this.decoded.set(i, d);
      const keep = new Set([i, i + 1, this.segOf(this.frame || 0), this.segOf(this.frame || 0) + 1, 0]);
      for (const j of [...this.decoded.keys()]) if (this.decoded.size > 6 && !keep.has(j)) this.decoded.delete(j);
      this.wake();
      return d;
    })();
    this.pendingSeg.set(i, p);
    p.finally(() => this.pendingSeg.delete(i)).catch(() => {});
    return p;
  }

  /** Make segment i's bytes arrive: wait for the running stream, or restart it at segment i. */
  async fetchSegment(i) {
    const cs = this.cs;
    const cutMsg = () => new FormatError(`${this.name}: frame ${i * this.segFrames} is not in the file's whole segments (${cs.tailError})`);
    if (this.available !== null && i * this.segFrames >= this.available) throw cutMsg();
    const ahead = () => cs.segments.filter((s) => s.start < cs.pos).length; // segments the stream has passed
    const near = this.streaming && i >= ahead() && i <= ahead() + 1;
    if (!near) {
      // hop from header to header (64 bytes each) up to segment i, then stream from it
      while (cs.segments.length <= i) {
        const last = cs.segments[cs.segments.length - 1];
        const at = last ? last.start + SEGM_SIZE + last.body : cs.restEnd;
        const h = parseSegmentHeader(await this.source.read(at, at + SEGM_SIZE), at, cs.segments.length, last ? last.stop : 0);
        this.api.stats.headerHops = (this.api.stats.headerHops || 0) + 1;
        this.api.stats.rangeRequests = this.source.requests;
        if (h.error || h.end) {
          cs.tailError = h.error || 'the end record comes first';
          throw cutMsg();
        }
        cs.segments[h.index] = h;
      }
      if (!this.rawSeg.has(i)) this.startStream(cs.segments[i].start);
    }
    await this.waitFor(() => this.rawSeg.has(i) || (!this.streaming && !this.rawSeg.has(i) && cs.stopped));
    if (!this.rawSeg.has(i)) throw cutMsg();
  }

  async decodeSegment(i, members) {
    const m = this.manifest;
    const sm = (n) => {
      const d = members.get(`s${i}/${n}`);
      if (!d) throw new FormatError(`segment ${i} lacks member s${i}/${n}`);
      return d;
    };
    const want = get(m, 'segments', 'members').map((n) => `s${i}/${n}`);
    if (want.join() !== [...members.keys()].join()) throw new FormatError(`segment ${i} holds members ${[...members.keys()]}, expected ${want}`);
    let head;
    try {
      head = JSON.parse(new TextDecoder('utf-8', { fatal: true }).decode(sm('header')));
    } catch (exc) {
      throw new FormatError(`segment ${i} header is not JSON (${exc.message})`);
    }
    const first = i * this.segFrames, frames = Math.min(this.segFrames, this.k - first);
    if (!head || head.first !== first || head.frames !== frames) throw new FormatError(`segment ${i} header does not match frames ${first}:${first + frames}`);
    // the segment's own pose fields, then those common to every segment (the manifest's win, as in
    // skingim.codec.decoder: mode, bits, bones, centers)
    const common = { ...get(m, 'stream', 'poses') };
    delete common.member;
    const ph = { ...(head.poses || {}), ...common };
    if (ph.frames !== frames || ph.bones !== this.bones) throw new FormatError(`segment ${i} poses are ${ph.frames} frames of ${ph.bones} bones, expected ${frames} of ${this.bones}`);
    const poses = await decodePoses(sm(get(m, 'stream', 'poses', 'member')), ph);
    let scales = new Float32Array(3 * frames); // rest domain "vertices": no DT, no scales
    if (this.useDT || m.stream.dt_scales) {
      const sc = sm(get(m, 'stream', 'dt_scales', 'member'));
      if (sc.length !== 12 * frames) throw new FormatError(`dt_scales holds ${sc.length} bytes, expected ${12 * frames}`);
      scales = new Float32Array(sc.buffer.slice(sc.byteOffset, sc.byteOffset + sc.length));
    }
    let fixes = null;
    const fx = m.stream.dt_fix;
    if (fx) {
      const domain = fx.domain || 'texel';
      const bound = domain === 'vertex' ? this.nOut : this.rest.lin.length;
      fixes = await decodeFixes(sm(fx.member), frames, bound, +fx.step, (fx.prediction || 'none') === 'previous-frame');
      if (domain === 'texel') for (const f of fixes) for (let j = 0; j < f.ids.length; j++) f.ids[j] = this.rest.lin[f.ids[j]];
    }
    const coefs = this.basis ? await decodeCoefs(sm(m.stream.basis.coefs || 'coefs'), frames, this.basis.m) : null;
    let video = null;
    if (this.useDT) {
      const t0 = performance.now();
      video = new DTVideo(m.video.codec, m.video.shape, frames);
      await video.init();
      await video.finish(sm(m.video.member));
      video.close();
      this.api.stats.videoDecodeMs = (this.api.stats.videoDecodeMs || 0) + performance.now() - t0;
    }
    return { first, frames, poses, scales, fixes, coefs, video };
  }

  ready() {
    const m = this.manifest;
    const d0 = this.decoded.get(0);
    if (d0.poses.b !== this.bones) throw new FormatError(`${this.name}: poses do not match the ${this.bones} bones of the skeleton`);
    this.fps = +(m.video.fps || 30);
    const o = this.rest.offset, s = this.rest.size;
    this.center = [0, 1, 2].map((a) => o[a] + s[a] / 2);
    this.radius = Math.hypot(...s) / 2;
    const slider = $('frame');
    slider.max = String(this.k - 1);
    slider.disabled = false;
    $('play').disabled = false;
    $('wire').disabled = false;
    Object.assign(this.api.stats, {
      frames: this.k, fps_file: this.fps, vertices: this.nOut, triangles: this.mesh.faces.length / 3,
      connectivity: m.connectivity || 'gim', restDomain: this.restDomain, skinning: m.skinning.method, dt: this.useDT,
      codec: this.useDT ? m.video.codec : null, webgl: this.renderer.gl.getParameter(this.renderer.gl.VERSION),
      segments: +m.segments.count, segmentFrames: this.segFrames,
    });
    this.api.state = 'ready';
    this.message(this.truncation || '', this.truncation ? 'warn' : 'info');
    this.showFrame(0);
    const params = new URLSearchParams(location.search);
    if (params.get('autoplay') !== '0') this.play(true);
    this.api.readback = (f) => this.readback(f);
    this.api.setFrame = (f) => this.seek(f);
    this.api.bench = (n) => this.bench(n);
    this.api.pause = () => this.play(false);
    // a rendering of positions given by the caller (the tests: the Python decoder's, or the
    // input's), with optionally a surface given too: {uv, colors, factor, faces (lists), image
    // (base64 of the image file's bytes), mimeType, sampler (a glTF sampler object)}
    this.api.renderReference = async (positions, surface = null) => {
      this.play(false);
      let ref = null;
      if (surface) {
        const f32 = (a) => (a ? Float32Array.from(a) : null);
        const image = surface.image
          ? await decodeImage(Uint8Array.from(atob(surface.image), (ch) => ch.charCodeAt(0)), surface.mimeType, 'reference image')
          : null;
        ref = {
          uv: f32(surface.uv), colors: f32(surface.colors), factor: surface.factor || [1, 1, 1, 1], image,
          sampler: samplerParams(surface.sampler), faces: surface.faces ? Uint32Array.from(surface.faces) : null,
        };
      }
      const { mvp, eye } = this.mvp();
      const l = eye.map((v, a) => v - this.center[a]);
      const n = Math.hypot(...l);
      this.renderer.drawReference(Float32Array.from(positions), mvp, l.map((v) => v / n), ref);
      return this.canvas.toDataURL('image/png'); // same task as the draw: the buffer is not preserved
    };
    // the decoded surface attributes (tests): uv / normals / colors as lists, input vertex order
    this.api.surfaceAttributes = () => Object.fromEntries(Object.entries(this.rest.att || {}).map(([k, a]) => [k, Array.from(a)]));
    this.api.snapshot = () => { this.redraw(); return this.canvas.toDataURL('image/png'); };
  }

  // ----------------------------------------------------------------------------------------------
  // playing

  mvp() {
    const c = this.canvas;
    const eye = [
      this.center[0] + this.dist * this.radius * Math.cos(this.el) * Math.sin(this.az),
      this.center[1] + this.dist * this.radius * Math.sin(this.el),
      this.center[2] + this.dist * this.radius * Math.cos(this.el) * Math.cos(this.az)];
    const P = perspective(0.7, c.width / c.height, this.radius * 0.05, this.radius * 10);
    return { mvp: multiply(P, lookAt(eye, this.center, [0, 1, 0])), eye };
  }

  /** Upload frame f's stream data (pose, DT frame, corrections); its segment must be decoded. */
  upload(f) {
    const d = this.decoded.get(this.segOf(f));
    const b = this.bones;
    const j = f - d.first;
    const pose = d.poses.data.subarray(16 * b * j, 16 * b * (j + 1));
    const dt = d.video ? d.video.frames[j] : null;
    let fix = d.fixes ? d.fixes[j] : null;
    if (d.coefs) fix = denseFix(this.basis.fields, d.coefs, j, this.basis.m, fix, this.basis.ids);
    this.renderer.uploadFrame(pose, dt, d.scales.subarray(3 * j, 3 * j + 3), fix);
  }

  /** Frames that can be shown: all, or those of the whole segments of a cut-off file. */
  playable() {
    return this.available === null ? this.k : this.available;
  }

  /** Show frame f once its segment is decoded (fetching it by range request if needed). */
  async seek(f) {
    f = Math.max(0, Math.min(this.k - 1, f | 0));
    if (!this.decoded.has(this.segOf(f))) {
      this.message(`Loading frames of segment ${this.segOf(f)} ...`);
      try {
        await this.segment(this.segOf(f));
      } catch (err) {
        this.message(this.wrap(err).message, 'warn');
        return false;
      }
      this.message(this.truncation || '', this.truncation ? 'warn' : 'info');
    }
    this.showFrame(f);
    return true;
  }

  showFrame(f) {
    f = Math.max(0, Math.min(this.k - 1, f | 0));
    const t0 = performance.now();
    this.upload(f);
    this.frame = f;
    this.redraw();
    this.cpuMs.push(performance.now() - t0);
    if (this.cpuMs.length > 600) this.cpuMs.shift();
    $('frame').value = String(f);
    $('frameLabel').textContent = `${f + 1} / ${this.k}`;
    const sorted = [...this.cpuMs].sort((a, b) => a - b);
    this.api.stats.cpuFrameMsMedian = sorted[sorted.length >> 1];
    this.api.stats.cpuFrameMsMean = this.cpuMs.reduce((a, b) => a + b, 0) / this.cpuMs.length;
    this.api.frame = f;
    // prefetch: decode the next segment while this one plays
    const nxt = this.segOf(f) + 1;
    if (nxt * this.segFrames < this.playable() && !this.decoded.has(nxt) && this.rawSeg.has(nxt)) this.segment(nxt).catch(() => {});
  }

  redraw() {
    const { mvp, eye } = this.mvp();
    const l = eye.map((v, a) => v - this.center[a]);
    const n = Math.hypot(...l);
    this.renderer.draw(mvp, l.map((v) => v / n));
  }

  play(on) {
    this.playing = on;
    $('play').textContent = on ? 'Pause' : 'Play';
    if (!on) return;
    let start = performance.now() - (this.frame / this.fps) * 1000;
    const tick = () => {
      if (!this.playing) return;
      const f = Math.floor(((performance.now() - start) / 1000) * this.fps) % this.playable();
      if (f !== this.frame) {
        if (this.decoded.has(this.segOf(f))) this.showFrame(f);
        else { // buffering: hold the frame until its segment is decoded
          this.segment(this.segOf(f)).catch(() => {});
          start = performance.now() - (this.frame / this.fps) * 1000;
        }
      }
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }

  async readback(f) {
    await this.segment(this.segOf(f));
    this.upload(f);
    const out = this.renderer.readback();
    this.upload(this.frame);
    return Array.from(out);
  }

  /**
   * Measure: n frames, each uploaded and drawn, then waited for (a 1-pixel readPixels forces the
   * GPU to finish), so fps is what the GPU (here software GL) sustains; cpu is the JS time of
   * upload + draw calls alone. The frames of the decoded segments are cycled.
   */
  bench(n = 120) {
    const gl = this.renderer.gl;
    const px = new Uint8Array(4);
    const cpu = [];
    const was = this.playing;
    this.playing = false;
    const frames = [];
    for (const d of this.decoded.values()) for (let j = 0; j < d.frames; j++) frames.push(d.first + j);
    const t0 = performance.now();
    for (let i = 0; i < n; i++) {
      const f = frames[i % frames.length];
      const c0 = performance.now();
      this.upload(f);
      this.redraw();
      cpu.push(performance.now() - c0);
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
    }
    const ms = performance.now() - t0;
    cpu.sort((a, b) => a - b);
    this.upload(this.frame);
    this.playing = was;
    if (was) this.play(true);
    return { frames: n, fps: (1000 * n) / ms, cpuMsMedian: cpu[n >> 1], cpuMsMean: cpu.reduce((a, b) => a + b, 0) / n };
  }

  // ----------------------------------------------------------------------------------------------
  // UI

  bindUI() {
    $('play').onclick = () => this.play(!this.playing);
    $('frame').oninput = (e) => { this.play(false); this.seek(+e.target.value); };
    $('wire').onchange = (e) => { this.renderer.wire = e.target.checked; if (this.api.state === 'ready') this.redraw(); };
    $('fileInput').onchange = (e) => { if (e.target.files[0]) this.open(e.target.files[0]); };
    const c = this.canvas;
    let drag = null;
    c.onpointerdown = (e) => { drag = [e.clientX, e.clientY]; c.setPointerCapture(e.pointerId); };
    c.onpointerup = () => { drag = null; };
    c.onpointermove = (e) => {
      if (!drag || this.api.state !== 'ready') return;
      this.az -= (e.clientX - drag[0]) * 0.01;
      this.el = Math.max(-1.5, Math.min(1.5, this.el + (e.clientY - drag[1]) * 0.01));
      drag = [e.clientX, e.clientY];
      this.redraw();
    };
    c.onwheel = (e) => {
      e.preventDefault();
      this.dist = Math.max(0.5, Math.min(10, this.dist * Math.exp(e.deltaY * 0.001)));
      if (this.api.state === 'ready') this.redraw();
    };
    document.body.ondragover = (e) => { e.preventDefault(); document.body.classList.add('drop'); };
    document.body.ondragleave = () => document.body.classList.remove('drop');
    document.body.ondrop = (e) => {
      e.preventDefault();
      document.body.classList.remove('drop');
      const f = e.dataTransfer.files[0];
      if (f) this.open(f);
    };
    const resize = () => {
      const r = c.getBoundingClientRect();
      c.width = Math.max(1, Math.round(r.width * devicePixelRatio));
      c.height = Math.max(1, Math.round(r.height * devicePixelRatio));
      if (this.api.state === 'ready') this.redraw();
    };
    new ResizeObserver(resize).observe(c);
    resize();
  }
}

const player = new Player();
const file = new URLSearchParams(location.search).get('file');
if (file) player.open(file).catch(() => {});
else player.message('Drop a .sgim file here, choose one above, or open ?file=URL');
