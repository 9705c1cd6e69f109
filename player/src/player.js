// The player: streams one .sgim (URL or dropped file) through the container parser, decodes the
// rest package while the stream arrives, starts the DT video decoder on the first video bytes, and
// plays once everything frame 0 needs has arrived. Per frame the CPU only uploads the pose, the DT
// frame and the correction set (Renderer.uploadFrame); the vertex shader does Algorithm 1.
//
// For tests and measurements the page exposes `window.skingim` (state, error, stats, and
// `readback(frame)`: the positions the vertex shader computed for that frame).

import { xzStats } from './bytes.js';
import { decodeFaces, decodeVertexMap, dracoStats } from './connectivity.js';
import { ContainerParser } from './container.js';
import { decodeFixes, FORMAT, FORMAT_VERSION, get, gimFaces, readRestPackage } from './decoder.js';
import { FormatError, UnsupportedError } from './errors.js';
import { decodeIsm, checkWsm } from './maps.js';
import { lookAt, multiply, perspective } from './mat4.js';
import { decodePoses } from './poses.js';
import { Renderer } from './renderer.js';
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
    const st = this.api.stats;
    try {
      let stream;
      if (typeof source === 'string') {
        const res = await fetch(source);
        if (!res.ok) throw new FormatError(`${this.name}: the server answered ${res.status} ${res.statusText}`);
        stream = res.body;
      } else {
        stream = source.stream();
      }
      this.members = new Map();
      this.tasks = [];
      this.parser = new ContainerParser(this.name, (m) => this.onMember(m), (m) => this.onPartial(m));
      const reader = stream.getReader();
      for (;;) {
        const { done, value } = await reader.read();
        if (done) break;
        this.parser.push(value);
        st.bytes = this.parser.len;
        if (this.error) throw this.error;
      }
      this.parser.finish();
      st.downloadMs = performance.now() - t0;
      st.videoChunksAtDownloadEnd = this.video ? this.video.submitted : 0;
      st.restBytes = this.parser.restBytes;
      await this.restPromise;
      await Promise.all(this.tasks);
      if (this.error) throw this.error;
      if (this.video) await this.video.waitFrame(0);
      st.readyMs = performance.now() - t0;
      st.restPackageMs = this.restMs;
      st.videoDecodeMs = this.video ? this.video.decodeMs : 0;
      if (this.video) st.firstVideoFrameAtMs = this.video.firstFrameAt - t0;
      st.xzMs = xzStats.ms;
      st.xzBytesIn = xzStats.bytesIn;
      st.xzBytesOut = xzStats.bytesOut;
      st.dracoMs = dracoStats.ms;
      st.dracoLoadMs = dracoStats.loadMs;
      this.ready();
    } catch (err) {
      this.fail(err instanceof FormatError || err instanceof UnsupportedError ? err : err);
    }
  }

  reset() {
    this.playing = false;
    this.error = null;
    this.restPromise = null;
    this.video = null;
    this.poses = null;
    this.scales = null;
    this.fixes = null;
    this.cpuMs = [];
    Object.assign(xzStats, { ms: 0, calls: 0, bytesIn: 0, bytesOut: 0 });
    this.api.state = 'idle';
    this.api.error = null;
    this.api.stats = {};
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

  /** Run an async decoding step; its failure stops the load with its message. */
  task(promise) {
    const p = promise.catch((err) => { if (!this.error) this.error = err; });
    this.tasks.push(p);
    return p;
  }

  wrap(err) {
    if (err instanceof FormatError && !err.message.startsWith(this.name)) return new FormatError(`${this.name}: ${err.message}`);
    if (err instanceof UnsupportedError) return new UnsupportedError(`${this.name}: ${err.message}`);
    return err;
  }

  checkManifest(m) {
    if (m.format !== FORMAT) throw new FormatError(`not a skingim animation stream (format ${m.format})`);
    if (m.format_version !== FORMAT_VERSION) throw new FormatError(`unsupported stream version ${m.format_version} (this player reads ${FORMAT_VERSION})`);
    const sk = get(m, 'skinning');
    if (!['lbs', 'dqs', 'orcs'].includes(sk.method)) throw new FormatError(`unknown skinning method ${sk.method}`);
    if (sk.method === 'orcs' && sk.centers !== 'texture') {
      throw new UnsupportedError('ORCS centers recomputed by the decoder (--centers recompute) are not supported by the player; encode with --centers texture');
    }
    const conn = m.connectivity || 'gim';
    if (!['gim', 'original'].includes(conn)) throw new FormatError(`unknown connectivity ${conn}`);
    this.useDT = m.dt !== false;
    if (this.useDT) checkCodec(get(m, 'video', 'codec'));
  }

  onMember({ name, data, section }) {
    try {
      if (section === 0) {
        this.manifest = this.parser.manifest;
        this.checkManifest(this.manifest);
        if (this.useDT) {
          const v = get(this.manifest, 'video');
          this.video = new DTVideo(v.codec, v.shape, +v.frames);
          this.videoInit = this.task(this.video.init().catch((e) => { throw this.wrap(e); }));
        }
        return;
      }
      this.members.set(name, data);
      const m = this.manifest;
      if (section === 2 && !this.restPromise) this.restPromise = this.task(this.decodeRest());
      if (name === get(m, 'stream', 'poses', 'member')) {
        this.task(decodePoses(data, get(m, 'stream', 'poses')).then((p) => { this.poses = p; }).catch((e) => { throw this.wrap(e); }));
      } else if (this.useDT && name === get(m, 'video', 'member')) {
        this.task(this.videoInit.then(() => this.video.finish(data)).catch((e) => { throw this.wrap(e); }));
      } else if (name === get(m, 'stream', 'dt_scales', 'member')) {
        const k = +get(m, 'video', 'frames');
        if (data.length !== 12 * k) throw new FormatError(`dt_scales holds ${data.length / 4} values, expected ${3 * k}`);
        this.scales = new Float32Array(data.buffer.slice(data.byteOffset, data.byteOffset + data.length));
      } else if (m.stream.dt_fix && name === m.stream.dt_fix.member) {
        this.task(this.decodeFix(data));
      }
    } catch (err) {
      if (!this.error) this.error = this.wrap(err);
    }
  }

  onPartial({ name, data }) {
    if (!this.useDT || !this.video || name !== this.manifest.video.member) return;
    if (!this.restPromise) this.restPromise = this.task(this.decodeRest());
    // feed whole IVF frames as they arrive, once the decoder is configured
    this.videoInit.then(() => { try { this.video.feed(data.slice()); } catch (e) { if (!this.error) this.error = this.wrap(e); } });
  }

  async decodeRest() {
    const t0 = performance.now();
    this.api.stats.restStartAtBytes = this.parser.len;
    try {
      const m = this.manifest;
      const rest = await readRestPackage(this.members, m);
      const b = +get(m, 'skeleton', 'bones');
      const idx = decodeIsm(rest.ismPlanes, rest.mapBits);
      for (let i = 0; i < idx.length; i++) if (idx[i] >= b) throw new FormatError('index skinning map refers to a bone beyond the skeleton');
      checkWsm(rest.wsmPlanes, rest.mapBits);
      if (m.skinning.method === 'orcs' && !rest.cor) throw new FormatError('the centers-of-rotation texture is missing');
      const conn = m.connectivity || 'gim';
      let mesh;
      if (conn === 'original') {
        const o = get(m, 'original');
        const n = +o.vertices;
        const { faces, order } = await decodeFaces(this.members.get('faces'), String(o.face_encoding), n, +o.faces);
        const vm = await decodeVertexMap(this.members.get('vertex_map'), n, rest.valid, order);
        mesh = { texels: vm.texels, bary: vm.bary, faces, original: true };
      } else {
        const nv = rest.lin.length;
        const texels = new Int32Array(3 * nv);
        const bary = new Float32Array(3 * nv);
        for (let i = 0; i < nv; i++) { texels.fill(rest.lin[i], 3 * i, 3 * i + 3); bary[3 * i] = 1; }
        mesh = { texels, bary, faces: gimFaces(rest), original: false };
      }
      this.rest = rest;
      this.mesh = mesh;
      this.bones = b;
      this.nOut = mesh.texels.length / 3;
      const fx = m.stream.dt_fix;
      if (fx && !['texel', 'vertex'].includes(fx.domain || 'texel')) throw new FormatError(`unknown correction domain ${fx.domain}`);
      const ts = performance.now();
      this.setupDone = () => { this.api.stats.gpuSetupMs = performance.now() - ts; };
      this.renderer.setup(rest, mesh, {
        method: m.skinning.method, bones: b,
        video: this.video ? { pw: this.video.pw, ph: this.video.ph, maxValue: this.video.maxValue } : null,
        fix: fx ? { domain: fx.domain || 'texel' } : null,
      });
      this.setupDone();
      this.restMs = performance.now() - t0;
      this.api.stats.restReadyAtMs = performance.now() - this.t0;
      this.api.stats.restReadyAtBytes = this.parser.len;
    } catch (err) {
      throw this.wrap(err);
    }
  }

  async decodeFix(data) {
    try {
      await this.restPromise;
      const fx = this.manifest.stream.dt_fix;
      const domain = fx.domain || 'texel';
      const pred = fx.prediction || 'none';
      if (!['none', 'previous-frame'].includes(pred)) throw new FormatError(`unknown correction prediction ${pred}`);
      const k = +this.manifest.video.frames;
      const bound = domain === 'vertex' ? this.nOut : this.rest.lin.length;
      const frames = await decodeFixes(data, k, bound, +fx.step, pred === 'previous-frame');
      if (domain === 'texel') for (const f of frames) for (let i = 0; i < f.ids.length; i++) f.ids[i] = this.rest.lin[f.ids[i]];
      this.fixes = frames;
    } catch (err) {
      throw this.wrap(err);
    }
  }

  ready() {
    const m = this.manifest;
    this.k = +m.video.frames;
    if (!this.poses || this.poses.k !== this.k || this.poses.b !== this.bones) {
      throw new FormatError(`${this.name}: poses do not match the ${this.k} frames and ${this.bones} bones of the stream`);
    }
    if (!this.scales) throw new FormatError(`${this.name}: member dt_scales is missing`);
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
      connectivity: m.connectivity || 'gim', skinning: m.skinning.method, dt: this.useDT,
      codec: this.useDT ? m.video.codec : null, webgl: this.renderer.gl.getParameter(this.renderer.gl.VERSION),
    });
    this.api.state = 'ready';
    this.message('');
    this.showFrame(0);
    const params = new URLSearchParams(location.search);
    if (params.get('autoplay') !== '0') this.play(true);
    this.api.readback = (f) => this.readback(f);
    this.api.setFrame = (f) => this.showFrame(f);
    this.api.bench = (n) => this.bench(n);
    this.api.pause = () => this.play(false);
    this.api.renderReference = (positions) => {
      this.play(false);
      const { mvp, eye } = this.mvp();
      const l = eye.map((v, a) => v - this.center[a]);
      const n = Math.hypot(...l);
      this.renderer.drawReference(Float32Array.from(positions), mvp, l.map((v) => v / n));
      return this.canvas.toDataURL('image/png'); // same task as the draw: the buffer is not preserved
    };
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

  /** Upload frame f's stream data (pose, DT frame, corrections). */
  upload(f) {
    const b = this.bones;
    const pose = this.poses.data.subarray(16 * b * f, 16 * b * (f + 1));
    const dt = this.video ? this.video.frames[f] : null;
    const fix = this.fixes ? this.fixes[f] : null;
    this.renderer.uploadFrame(pose, dt, this.scales.subarray(3 * f, 3 * f + 3), fix);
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
    const start = performance.now() - (this.frame / this.fps) * 1000;
    const tick = () => {
      if (!this.playing) return;
      const f = Math.floor(((performance.now() - start) / 1000) * this.fps) % this.k;
      if (f !== this.frame) this.showFrame(f);
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }

  readback(f) {
    this.upload(f);
    const out = this.renderer.readback();
    this.upload(this.frame);
    return Array.from(out);
  }

  /**
   * Measure: n frames, each uploaded and drawn, then waited for (a 1-pixel readPixels forces the
   * GPU to finish), so fps is what the GPU (here software GL) sustains; cpu is the JS time of
   * upload + draw calls alone.
   */
  bench(n = 120) {
    const gl = this.renderer.gl;
    const px = new Uint8Array(4);
    const cpu = [];
    const was = this.playing;
    this.playing = false;
    const t0 = performance.now();
    for (let i = 0; i < n; i++) {
      const f = i % this.k;
      const c0 = performance.now();
      this.upload(f);
      this.redraw();
      cpu.push(performance.now() - c0);
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
    }
    const ms = performance.now() - t0;
    cpu.sort((a, b) => a - b);
    this.playing = was;
    if (was) this.play(true);
    return { frames: n, fps: (1000 * n) / ms, cpuMsMedian: cpu[n >> 1], cpuMsMean: cpu.reduce((a, b) => a + b, 0) / n };
  }

  // ----------------------------------------------------------------------------------------------
  // UI

  bindUI() {
    $('play').onclick = () => this.play(!this.playing);
    $('frame').oninput = (e) => { this.play(false); this.showFrame(+e.target.value); };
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
