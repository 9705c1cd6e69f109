// The page around the canvas: messages, the controls (play, frame slider, speed, loop, wireframe,
// file input, drop anywhere), the fps readout, and the orbit camera (drag to orbit, wheel to
// zoom). The player (player.js) calls `message`, `showFrame`, `setPlaying`, `enable`; the UI calls
// the player's `play`, `seek`, `open`, `redraw`, `setSpeed`, `setLoop`.

import { lookAt, multiply, perspective } from './render/mat4.js';

const $ = (id) => document.getElementById(id);

/** The orbit camera around the model's bounding sphere: azimuth, elevation, distance in radii. */
export class OrbitCamera {
  constructor() {
    this.az = 0.6;
    this.el = 0.25;
    this.dist = 2.2;
    this.center = [0, 0, 0];
    this.radius = 1;
  }

  frame(offset, size) {
    this.center = [0, 1, 2].map((a) => offset[a] + size[a] / 2);
    this.radius = Math.hypot(...size) / 2;
  }

  orbit(dx, dy) {
    this.az -= dx * 0.01;
    this.el = Math.max(-1.5, Math.min(1.5, this.el + dy * 0.01));
  }

  zoom(deltaY) {
    this.dist = Math.max(0.5, Math.min(10, this.dist * Math.exp(deltaY * 0.001)));
  }

  /** {mvp, light}: the model-view-projection for a canvas of aspect w / h, the unit eye direction. */
  view(w, h) {
    const r = this.dist * this.radius, c = this.center;
    const eye = [c[0] + r * Math.cos(this.el) * Math.sin(this.az), c[1] + r * Math.sin(this.el),
      c[2] + r * Math.cos(this.el) * Math.cos(this.az)];
    const P = perspective(0.7, w / h, this.radius * 0.05, this.radius * 10);
    const l = eye.map((v, a) => v - c[a]);
    const n = Math.hypot(...l);
    return { mvp: multiply(P, lookAt(eye, c, [0, 1, 0])), light: l.map((v) => v / n) };
  }
}

const FPS_WINDOW_MS = 2000;

/** Frames shown per second over the last two seconds of playback (the readout). */
class FpsMeter {
  constructor() { this.times = []; }

  reset() { this.times = []; }

  tick(t) {
    this.times.push(t);
    while (this.times.length && this.times[0] < t - FPS_WINDOW_MS) this.times.shift();
  }

  /** null until two frames were shown within the window. */
  value(now) {
    const ts = this.times.filter((t) => t >= now - FPS_WINDOW_MS);
    if (ts.length < 2) return null;
    return (1000 * (ts.length - 1)) / Math.max(1, ts[ts.length - 1] - ts[0]);
  }
}

export class UI {
  constructor(player, canvas) {
    this.player = player;
    this.canvas = canvas;
    this.camera = new OrbitCamera();
    this.fps = new FpsMeter();
    this.bind();
  }

  message(text, kind = 'info') {
    const m = $('message');
    m.textContent = text;
    m.className = kind;
    m.hidden = !text;
  }

  title(text) {
    $('title').textContent = text;
  }

  /** A file is ready: k frames; the controls work from now on. */
  enable(k) {
    const slider = $('frame');
    slider.max = String(k - 1);
    for (const id of ['frame', 'play', 'wire', 'speed', 'loop']) $(id).disabled = false;
  }

  showFrame(f, k, playing) {
    $('frame').value = String(f);
    $('frameLabel').textContent = `${f + 1} / ${k}`;
    if (playing) this.fps.tick(performance.now());
    this.updateFps();
  }

  updateFps() {
    const v = this.player.playing ? this.fps.value(performance.now()) : null;
    $('fps').textContent = v === null ? '- fps' : `${v.toFixed(1)} fps`;
    this.player.api.stats.displayFps = v;
  }

  setPlaying(on) {
    $('play').textContent = on ? 'Pause' : 'Play';
    this.fps.reset();
    this.updateFps();
  }

  /** The speed and loop the page starts with (?speed=2, ?loop=0), shown in the controls. */
  initial(params) {
    const speed = Number(params.get('speed') || 1);
    if (speed > 0 && Number.isFinite(speed)) {
      const sel = $('speed');
      if (![...sel.options].some((o) => Number(o.value) === speed)) sel.add(new Option(`${speed}x`, String(speed)));
      sel.value = String(speed);
    }
    $('loop').checked = params.get('loop') !== '0';
    return { speed: Number($('speed').value), loop: $('loop').checked };
  }

  bind() {
    const p = this.player;
    $('play').onclick = () => p.play(!p.playing);
    $('frame').oninput = (e) => { p.play(false); p.seek(+e.target.value); };
    $('wire').onchange = (e) => { p.setWire(e.target.checked); };
    $('speed').onchange = (e) => p.setSpeed(Number(e.target.value));
    $('loop').onchange = (e) => p.setLoop(e.target.checked);
    $('fileInput').onchange = (e) => { if (e.target.files[0]) p.open(e.target.files[0]); };
    const c = this.canvas;
    let drag = null;
    c.onpointerdown = (e) => { drag = [e.clientX, e.clientY]; c.setPointerCapture(e.pointerId); };
    c.onpointerup = () => { drag = null; };
    c.onpointermove = (e) => {
      if (!drag || p.api.state !== 'ready') return;
      this.camera.orbit(e.clientX - drag[0], e.clientY - drag[1]);
      drag = [e.clientX, e.clientY];
      p.redraw();
    };
    c.onwheel = (e) => {
      e.preventDefault();
      this.camera.zoom(e.deltaY);
      if (p.api.state === 'ready') p.redraw();
    };
    document.body.ondragover = (e) => { e.preventDefault(); document.body.classList.add('drop'); };
    document.body.ondragleave = () => document.body.classList.remove('drop');
    document.body.ondrop = (e) => {
      e.preventDefault();
      document.body.classList.remove('drop');
      const f = e.dataTransfer.files[0];
      if (f) p.open(f);
    };
    const resize = () => {
      const r = c.getBoundingClientRect();
      c.width = Math.max(1, Math.round(r.width * devicePixelRatio));
      c.height = Math.max(1, Math.round(r.height * devicePixelRatio));
      if (p.api.state === 'ready') p.redraw();
    };
    new ResizeObserver(resize).observe(c);
    resize();
    setInterval(() => this.updateFps(), 500);
  }
}
