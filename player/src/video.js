// The DT video member (skingim/video.py): IVF streams (svtav1: 10-bit 4:2:0 with x, y, z stacked
// in the luma plane, 3 ph x pw; vp9: 8-bit 4:4:4, one coordinate per plane), decoded with
// WebCodecs as the bytes arrive. Every decoded frame is kept as one Uint16Array of 3 ph x pw
// values (the coordinate planes stacked; the padding is cropped by the shader), which the player
// uploads as an R16UI texture when it shows the frame.

import { FormatError, UnsupportedError } from './errors.js';

// padding of skingim.video._padded_size: (align, min_size)
const SPECS = {
  svtav1: { fourcc: 'AV01', layout: 'luma', bits: 10, align: 8, min: 64 },
  vp9: { fourcc: 'VP90', layout: 'planes', bits: 8, align: 2, min: 16 },
};

export function paddedSize(codec, H, W) {
  const s = SPECS[codec];
  const up = (v) => Math.max(s.min, Math.ceil(v / s.align) * s.align);
  return [up(H), up(W)];
}

/** The video codecs the player reads, and why the others are not (their backend is not WebCodecs). */
export function checkCodec(codec) {
  if (!SPECS[codec]) {
    throw new UnsupportedError(`DT video codec ${codec} is not playable in the browser (the player reads svtav1 and vp9 IVF streams; re-encode with --codec svtav1)`);
  }
  return SPECS[codec];
}

function webcodecsConfig(codec, width, height) {
  if (codec === 'svtav1') return { codec: 'av01.0.08M.10', codedWidth: width, codedHeight: height };
  return { codec: 'vp09.01.10.08.03', codedWidth: width, codedHeight: height };
}

export class DTVideo {
  /**
   * @param {string} codec manifest video.codec
   * @param {[number, number]} shape manifest video.shape [H, W]
   * @param {number} frames expected frame count
   */
  constructor(codec, shape, frames) {
    this.codec = codec;
    this.spec = checkCodec(codec);
    this.H = shape[0];
    this.W = shape[1];
    [this.ph, this.pw] = paddedSize(codec, this.H, this.W);
    this.k = frames;
    this.maxValue = 2 ** this.spec.bits - 1;
    this.frames = []; // Uint16Array (3 ph x pw) per decoded frame
    this.pos = 0; // next unparsed byte of the member
    this.headerDone = false;
    this.decoder = null;
    this.error = null;
    this.listeners = [];
    this.submitted = 0;
    this.nOut = 0; // frames handed out by the decoder
    this.nReady = 0; // frames 0..nReady-1 copied out
    this.pending = [];
    this.decodeMs = 0;
  }

  static supported() {
    return typeof VideoDecoder !== 'undefined';
  }

  async init() {
    if (!DTVideo.supported()) throw new UnsupportedError('this browser has no WebCodecs VideoDecoder: the DT video cannot be decoded');
    const [ph, pw] = [this.ph, this.pw];
    const h = this.spec.layout === 'luma' ? 3 * ph : ph;
    const cfg = webcodecsConfig(this.codec, pw, h);
    const sup = await VideoDecoder.isConfigSupported(cfg);
    if (!sup.supported) throw new UnsupportedError(`this browser's WebCodecs cannot decode ${cfg.codec} (${this.codec} DT video)`);
    this.decoder = new VideoDecoder({
      output: (frame) => { this.pending.push(this.onFrame(frame, this.nOut++)); },
      error: (e) => { this.fail(new FormatError(`DT video: decoding failed (${e.message})`)); },
    });
    this.decoder.configure(cfg);
  }

  fail(err) {
    if (!this.error) this.error = err;
    for (const l of this.listeners) l();
  }

  async onFrame(frame, idx) {
    try {
      const t0 = performance.now();
      const { ph, pw } = this;
      const lumaRows = this.spec.layout === 'luma' ? 3 * ph : ph;
      if (frame.codedWidth < pw || frame.codedHeight < lumaRows) {
        throw new FormatError(`DT video: frame ${frame.codedWidth}x${frame.codedHeight} smaller than the expected ${pw}x${lumaRows}`);
      }
      const size = frame.allocationSize();
      const buf = new Uint8Array(size);
      const layout = await frame.copyTo(buf);
      const wide = this.spec.bits > 8;
      const out = new Uint16Array(3 * ph * pw);
      const readPlane = (p, rows, dstRow) => {
        const { offset, stride } = layout[p];
        for (let y = 0; y < rows; y++) {
          const o = offset + y * stride;
          const d = (dstRow + y) * pw;
          if (wide) {
            const row = new Uint16Array(buf.buffer, o, pw); // offsets of 16-bit planes are even
            out.set(row, d);
          } else {
            for (let x = 0; x < pw; x++) out[d + x] = buf[o + x];
          }
        }
      };
      if (this.spec.layout === 'luma') readPlane(0, 3 * ph, 0);
      else for (let c = 0; c < 3; c++) readPlane(c, ph, c * ph);
      this.frames[idx] = out;
      if (idx === 0) this.firstFrameAt = performance.now();
      while (this.frames[this.nReady]) this.nReady++;
      this.decodeMs += performance.now() - t0;
    } catch (e) {
      this.fail(e instanceof FormatError ? e : new FormatError(`DT video: ${e.message}`));
    } finally {
      frame.close();
      for (const l of this.listeners) l();
    }
  }

  /** Feed the member's bytes received so far (a growing prefix); complete IVF frames are decoded. */
  feed(data) {
    if (this.error) return;
    const dv = new DataView(data.buffer, data.byteOffset, data.byteLength);
    if (!this.headerDone) {
      if (data.length < 32) return;
      const sig = String.fromCharCode(...data.subarray(0, 4));
      const fourcc = String.fromCharCode(...data.subarray(8, 12));
      if (sig !== 'DKIF') throw new FormatError('DT video: not an IVF stream');
      if (fourcc !== this.spec.fourcc) throw new FormatError(`DT video: IVF holds ${fourcc}, the manifest says ${this.codec}`);
      this.pos = dv.getUint16(6, true);
      this.headerDone = true;
    }
    while (data.length - this.pos >= 12) {
      const n = dv.getUint32(this.pos, true);
      if (data.length - this.pos - 12 < n) break;
      const ts = Number(dv.getBigUint64(this.pos + 4, true));
      const chunk = new EncodedVideoChunk({
        type: this.submitted === 0 ? 'key' : 'delta', timestamp: ts, data: data.slice(this.pos + 12, this.pos + 12 + n),
      });
      this.decoder.decode(chunk);
      this.submitted++;
      this.pos += 12 + n;
    }
  }

  /** The member is complete: flush the decoder, check the frame count. */
  async finish(data) {
    this.feed(data);
    if (this.pos !== data.length) throw new FormatError('DT video: the IVF stream ends inside a frame');
    await this.decoder.flush();
    await Promise.all(this.pending);
    if (this.error) throw this.error;
    if (this.nReady < this.k) throw new FormatError(`DT video holds ${this.nReady} frames, expected ${this.k}`);
  }

  /** Free the WebCodecs decoder (the frames copied out stay). */
  close() {
    if (this.decoder && this.decoder.state !== 'closed') this.decoder.close();
    this.decoder = null;
  }

  /** Resolves when frame f is decoded. */
  waitFrame(f) {
    return new Promise((resolve, reject) => {
      const check = () => {
        if (this.error) { reject(this.error); return true; }
        if (this.nReady > f) { resolve(); return true; }
        return false;
      };
      if (check()) return;
      const l = () => { if (check()) this.listeners.splice(this.listeners.indexOf(l), 1); };
      this.listeners.push(l);
    });
  }
}
