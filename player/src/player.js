// The player page: streams one .sgim (URL or dropped file; stream.js), decodes the rest package
// with the decoder of its rest domain (codec/decoder.js) as soon as it has arrived and verified,
// then each segment (poses, DT scales, corrections, coefficients, and its own DT video: video.js)
// as it arrives, and plays once segment 0 is decoded. Per frame the CPU only uploads the pose, the
// DT frame and the correction set (render/renderer.js uploadFrame); the vertex shader of the rest
// domain (render/geometry.js, render/shaders.js) runs the frame. The page around it: ui.js.
//
// For tests and measurements the page exposes `window.skingim` (state, error, stats, and
// `readback(frame)`: the positions the vertex shader computed for that frame).

import { denseFix } from './codec/basis.js';
import { xzStats } from './bytes.js';
import { Decoder } from './codec/decoder.js';
import { dracoStats } from './codec/draco.js';
import { decodeImage, readSurface, samplerParams } from './codec/surface.js';
import { FormatError, UnsupportedError } from './errors.js';
import { GimGeometry, VertexGeometry } from './render/geometry.js';
import { Renderer } from './render/renderer.js';
import { FileStream } from './stream.js';
import { UI } from './ui.js';
import { checkCodec, DTVideo } from './video.js';

const MAX_DECODED = 6; // decoded segments kept (their DT frames are the large part)

class Player {
  constructor() {
    this.canvas = document.getElementById('view');
    this.api = { state: 'idle', error: null, stats: {}, log: [] };
    window.skingim = this.api;
    this.playing = false;
    this.frame = 0;
    this.cpuMs = [];
    this.params = new URLSearchParams(location.search);
    this.ui = new UI(this, this.canvas);
    ({ speed: this.speed, loop: this.loop } = this.ui.initial(this.params));
  }

  fail(err) {
    const known = err instanceof FormatError || err instanceof UnsupportedError;
    const text = known ? err.message : `${this.name}: ${err.message || err}`;
    this.api.state = 'error';
    this.api.error = text;
    this.playing = false;
    this.ui.message(known ? `Cannot play ${text}` : `Player error: ${text}`, 'error');
    console.error(err);
  }

  wrap(err) {
    for (const E of [FormatError, UnsupportedError]) if (err instanceof E && !err.message.startsWith(this.name)) return new E(`${this.name}: ${err.message}`);
    return err;
  }

  // ----------------------------------------------------------------------------------------------
  // loading

  async open(src) {
    this.reset();
    const t0 = this.t0 = performance.now();
    this.name = typeof src === 'string' ? decodeURIComponent(src.split('/').pop()) : src.name;
    this.ui.title(this.name);
    this.api.state = 'loading';
    this.ui.message(`Loading ${this.name} ...`);
    const token = this.token = {};
    try {
      const fs = this.fs = new FileStream(src, this.name, {
        rest: () => { this.restPromise = this.decodeRest(); this.restPromise.catch(() => {}); },
        segment: (h) => this.onSegment(h),
        error: (err) => {
          fs.fail(this.wrap(err));
          if (this.api.state === 'ready') this.fail(fs.error);
        },
        ended: (count) => this.ended(count),
      }, this.api.stats, t0);
      fs.start(0);
      await fs.waitFor(() => this.decoded.has(0) || (fs.cs.stopped && fs.cs.segments.every((s) => !s.verified)));
      if (token !== this.token) return;
      if (!this.decoded.has(0)) {
        throw new FormatError(`${this.name}: truncated file: not one whole segment (${fs.cs.tailError})`);
      }
      Object.assign(this.api.stats, {
        readyMs: performance.now() - t0, startBytes: fs.cs.received, restPackageMs: this.restMs,
        xzMs: xzStats.ms, xzBytesIn: xzStats.bytesIn, xzBytesOut: xzStats.bytesOut,
        dracoMs: dracoStats.ms, dracoLoadMs: dracoStats.loadMs, digests: fs.cs.digests,
      });
      this.ready();
    } catch (err) {
      this.fail(this.wrap(err));
    }
  }

  /** The stream reached the end record (`count` segments) or the cut (null). */
  ended(count) {
    const fs = this.fs;
    if (count !== null) {
      const n = this.decoder ? this.decoder.header.segCount : count;
      if (count !== n) fs.error = new FormatError(`${this.name}: ${count} segments, the manifest declares ${n}`);
      return;
    }
    this.api.availableFrames = fs.available;
    fs.truncation = `${this.name} is cut off: ${fs.cs.tailError}. Frames 0-${fs.available - 1} of ${this.k} play; the rest of the file is missing.`;
    if (this.api.state === 'ready') this.ui.message(fs.truncation, 'warn');
  }

  reset() {
    if (this.fs) this.fs.close();
    this.fs = null;
    this.playing = false;
    this.restPromise = null;
    this.decoder = null;
    this.decoded = new Map(); // segment index -> SegmentData (codec/decoder.js) plus its video
    this.surface = null; // what surface.readSurface gives (vertex-domain rest package)
    this.pendingSeg = new Map(); // segment index -> promise of its decode
    this.cpuMs = [];
    Object.assign(xzStats, { ms: 0, calls: 0, bytesIn: 0, bytesOut: 0 });
    Object.assign(this.api, { state: 'idle', error: null, stats: {}, availableFrames: null });
    if (!this.renderer) {
      try {
        // ?aa=0 turns multisampling off (software GL rasterizes several times faster without it)
        this.renderer = new Renderer(this.canvas, this.params.get('aa') !== '0');
      } catch (err) {
        this.fail(new UnsupportedError(err.message));
        throw err;
      }
    }
  }

  async decodeRest() {
    const t0 = performance.now();
    const fs = this.fs;
    this.api.stats.restStartAtBytes = fs.cs.received;
    try {
      const dec = new Decoder(this.name, fs.cs.manifest, fs.cs.restMembers);
      const h = dec.header;
      if (h.dt) checkCodec(h.video.codec);
      await dec.open();
      this.decoder = dec;
      this.k = h.frames;
      this.segFrames = h.segFrames;
      const rest = dec.rest;
      let geometry;
      if (rest.domain === 'vertices') {
        // UVs, colours and the base colour texture of original.surface (null without one)
        this.surface = await readSurface(fs.cs.restMembers, h.manifest, rest.att, rest.faces.length / 3);
        if (this.surface) this.api.stats.surface = this.surface.info;
        if (rest.basis) this.basisIds = Int32Array.from({ length: rest.n }, (_, i) => i);
        geometry = new VertexGeometry(rest, this.surface);
      } else {
        geometry = new GimGeometry(rest);
      }
      this.geometry = geometry;
      const v = h.dt ? new DTVideo(h.video.codec, h.video.shape, 0) : null;
      const ts = performance.now();
      this.renderer.setup(geometry, {
        method: h.method, bones: h.bones,
        video: v ? { pw: v.pw, ph: v.ph, maxValue: v.maxValue } : null,
        fix: h.fix || rest.basis ? { domain: h.fix ? h.fix.domain : 'vertex' } : null,
      }, this.surface);
      this.api.stats.gpuSetupMs = performance.now() - ts;
      this.restMs = performance.now() - t0;
      this.api.stats.restReadyAtMs = performance.now() - this.t0;
      this.api.stats.restReadyAtBytes = fs.cs.received;
    } catch (err) {
      const e = this.wrap(err);
      fs.fail(e);
      throw e;
    }
  }

  /** A segment arrived and verified: decode it if nothing is decoded ahead of it. */
  async onSegment(h) {
    try {
      await this.restPromise;
    } catch {
      return;
    }
    // decode what the playback needs next (segment 0 first, then the one after the shown frame)
    const want = this.api.state === 'ready' ? this.segOf(this.frame) : 0;
    if (h.index === want || h.index === want + 1 || this.pendingSeg.size === 0) {
      this.segment(h.index).catch((e) => {
        if (this.api.state === 'ready' || this.fs.error) return; // a later seek shows it
        this.fs.fail(this.wrap(e));
      });
    }
    this.fs.wake();
  }

  segOf(f) {
    return Math.floor(f / this.segFrames);
  }

  /**
   * Decoded segment i (codec/decoder.js decodeSegment plus its video): from the bytes kept, or
   * fetched first (hopping over the segment headers by range requests, then streaming from it).
   * At most MAX_DECODED decoded segments are kept.
   */
  segment(i) {
    if (this.decoded.has(i)) return Promise.resolve(this.decoded.get(i));
    if (this.pendingSeg.has(i)) return this.pendingSeg.get(i);
    const p = (async () => {
      if (!this.fs.raw.has(i)) await this.fs.fetch(i, this.segFrames);
      const d = await this.decodeSegment(i, this.fs.raw.get(i));
      this.decoded.set(i, d);
      const keep = new Set([i, i + 1, this.segOf(this.frame || 0), this.segOf(this.frame || 0) + 1, 0]);
      for (const j of [...this.decoded.keys()]) if (this.decoded.size > MAX_DECODED && !keep.has(j)) this.decoded.delete(j);
      this.fs.wake();
      return d;
    })();
    this.pendingSeg.set(i, p);
    p.finally(() => this.pendingSeg.delete(i)).catch(() => {});
    return p;
  }

  async decodeSegment(i, members) {
    const dec = this.decoder, h = dec.header;
    const seg = await dec.segment(i, members);
    seg.gpuFixes = this.geometry.gpuFixes(seg.fixes, h.fix && h.fix.domain);
    seg.video = null;
    if (h.dt) {
      const t0 = performance.now();
      const video = new DTVideo(h.video.codec, h.video.shape, seg.frames);
      await video.init();
      await video.finish(members.get(`s${i}/${h.video.member}`) || new Uint8Array(0));
      video.close();
      seg.video = video;
      this.api.stats.videoDecodeMs = (this.api.stats.videoDecodeMs || 0) + performance.now() - t0;
    }
    return seg;
  }

  ready() {
    const h = this.decoder.header, rest = this.decoder.rest;
    const d0 = this.decoded.get(0);
    if (d0.poses.b !== h.bones) throw new FormatError(`${this.name}: poses do not match the ${h.bones} bones of the skeleton`);
    this.fps = h.fps;
    this.ui.camera.frame(rest.offset, rest.size);
    this.ui.enable(this.k);
    Object.assign(this.api.stats, {
      frames: this.k, fps_file: this.fps, vertices: rest.nOut, triangles: rest.faces.length / 3,
      connectivity: h.connectivity, restDomain: h.restDomain, skinning: h.method, dt: h.dt,
      codec: h.dt ? h.video.codec : null, webgl: this.renderer.gl.getParameter(this.renderer.gl.VERSION),
      segments: h.segCount, segmentFrames: this.segFrames,
    });
    this.api.state = 'ready';
    this.ui.message(this.fs.truncation || '', this.fs.truncation ? 'warn' : 'info');
    this.showFrame(0);
    if (this.params.get('autoplay') !== '0') this.play(true);
    this.exposeApi();
  }

  /** The test and measurement hooks of window.skingim. */
  exposeApi() {
    const api = this.api;
    api.readback = (f) => this.readback(f);
    api.setFrame = (f) => this.seek(f);
    api.bench = (n) => this.bench(n);
    api.pause = () => this.play(false);
    api.play = () => this.play(true);
    api.setSpeed = (s) => this.setSpeed(s);
    api.setLoop = (on) => this.setLoop(on);
    api.playing = () => this.playing;
    // a rendering of positions given by the caller (the tests: the Python decoder's, or the
    // input's), with optionally a surface given too: {uv, colors, factor, faces (lists), image
    // (base64 of the image file's bytes), mimeType, sampler (a glTF sampler object)}
    api.renderReference = async (positions, surface = null) => {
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
      const { mvp, light } = this.view();
      this.renderer.drawReference(Float32Array.from(positions), mvp, light, ref);
      return this.canvas.toDataURL('image/png'); // same task as the draw: the buffer is not preserved
    };
    // the decoded surface attributes (tests): uv / normals / colors as lists, input vertex order
    api.surfaceAttributes = () => Object.fromEntries(Object.entries(this.decoder.rest.att || {}).map(([k, a]) => [k, Array.from(a)]));
    api.snapshot = () => { this.redraw(); return this.canvas.toDataURL('image/png'); };
  }

  // ----------------------------------------------------------------------------------------------
  // playing

  view() {
    return this.ui.camera.view(this.canvas.width, this.canvas.height);
  }

  /** Upload frame f's stream data (pose, DT frame, corrections); its segment must be decoded. */
  upload(f) {
    const d = this.decoded.get(this.segOf(f));
    const b = this.decoder.header.bones;
    const j = f - d.first;
    const pose = d.poses.data.subarray(16 * b * j, 16 * b * (j + 1));
    const dt = d.video ? d.video.frames[j] : null;
    let fix = d.gpuFixes ? d.gpuFixes[j] : null;
    const rest = this.decoder.rest;
    if (d.coefs) fix = denseFix(rest.basis, d.coefs, j, this.decoder.header.basis.m, fix, this.basisIds);
    this.renderer.uploadFrame(pose, dt, d.scales.subarray(3 * j, 3 * j + 3), fix);
  }

  /** Frames that can be shown: all, or those of the whole segments of a cut-off file. */
  playable() {
    return this.fs.available === null ? this.k : this.fs.available;
  }

  /** Show frame f once its segment is decoded (fetching it by range request if needed). */
  async seek(f) {
    f = Math.max(0, Math.min(this.k - 1, f | 0));
    if (!this.decoded.has(this.segOf(f))) {
      this.ui.message(`Loading frames of segment ${this.segOf(f)} ...`);
      try {
        await this.segment(this.segOf(f));
      } catch (err) {
        this.ui.message(this.wrap(err).message, 'warn');
        return false;
      }
      this.ui.message(this.fs.truncation || '', this.fs.truncation ? 'warn' : 'info');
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
    this.ui.showFrame(f, this.k, this.playing);
    const sorted = [...this.cpuMs].sort((a, b) => a - b);
    this.api.stats.cpuFrameMsMedian = sorted[sorted.length >> 1];
    this.api.stats.cpuFrameMsMean = this.cpuMs.reduce((a, b) => a + b, 0) / this.cpuMs.length;
    this.api.frame = f;
    // prefetch: decode the next segment while this one plays
    const nxt = this.segOf(f) + 1;
    if (nxt * this.segFrames < this.playable() && !this.decoded.has(nxt) && this.fs.raw.has(nxt)) this.segment(nxt).catch(() => {});
  }

  redraw() {
    const { mvp, light } = this.view();
    this.renderer.draw(mvp, light);
  }

  setWire(on) {
    this.renderer.wire = on;
    if (this.api.state === 'ready') this.redraw();
  }

  /** Playback speed (1: the file's fps); the shown frame stays where it is. */
  setSpeed(s) {
    this.speed = s;
    if (this.playing) this.play(true);
  }

  setLoop(on) {
    this.loop = on;
  }

  /**
   * Play (or pause): the frame shown is the one of the playback clock, fps x speed frames a second
   * from the frame shown when play started; at the last playable frame it wraps (loop) or stops.
   */
  play(on) {
    this.playing = on;
    this.ui.setPlaying(on);
    if (!on) return;
    const n = this.playable();
    let from = this.frame;
    if (!this.loop && from >= n - 1) from = 0; // play again from the start
    const token = this.playToken = {};
    const restart = (f) => { this.start = performance.now() - (f / (this.fps * this.speed)) * 1000; };
    restart(from);
    if (from !== this.frame && this.decoded.has(this.segOf(from))) this.showFrame(from);
    const tick = () => {
      if (!this.playing || token !== this.playToken) return;
      const pos = Math.floor(((performance.now() - this.start) / 1000) * this.fps * this.speed);
      const last = this.playable() - 1;
      if (!this.loop && pos >= last) {
        if (this.frame !== last && this.decoded.has(this.segOf(last))) this.showFrame(last);
        if (this.frame === last) { this.play(false); return; }
      }
      const f = this.loop ? pos % this.playable() : Math.min(pos, last);
      if (f !== this.frame) {
        if (this.decoded.has(this.segOf(f))) this.showFrame(f);
        else { // buffering: hold the frame until its segment is decoded
          this.segment(this.segOf(f)).catch(() => {});
          restart(this.frame);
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
}

const player = new Player();
const file = player.params.get('file');
if (file) player.open(file).catch(() => {});
else player.ui.message('Drop a .sgim file here, choose one above, or open ?file=URL');
