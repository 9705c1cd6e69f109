// Streaming a .sgim into the page: one request at a time from byte 0 (or from a segment header
// found by hopping: a seek to a segment the stream has not reached aborts the request, reads the
// 64-byte segment headers by range requests up to it, and restarts the stream there), the bytes fed
// to the container parser (container.js), which calls back once the rest package and each segment
// verified. A file cut off inside its segments: the whole segments before the cut are `available`,
// `truncation` says what is missing.

import { ContainerStream, parseSegmentHeader, SEGM_SIZE } from './container.js';
import { FormatError } from './errors.js';
import { Source } from './source.js';

export class FileStream {
  /**
   * @param {string|File} src a URL or a dropped File; `name` is used in messages
   * @param {object} on {rest(), segment(header, members), error(err), ended()}: the parser's events
   * @param {object} stats the page's measurements (bytes, range requests, timings)
   * @param {number} t0 the page's start time (performance.now)
   */
  constructor(src, name, on, stats, t0) {
    this.name = name;
    this.on = on;
    this.stats = stats;
    this.t0 = t0;
    this.source = new Source(src, name);
    this.cs = new ContainerStream(name, this.source.size);
    this.cs.onRest = () => on.rest();
    this.cs.onSegment = (h, members) => { this.raw.set(h.index, members); return on.segment(h, members); };
    this.raw = new Map(); // segment index -> members (kept: a few hundred bytes a frame)
    this.waiters = [];
    this.error = null;
    this.available = null; // frames of the whole segments of a cut-off file
    this.truncation = null;
    this.streaming = false;
    this.abort = null;
  }

  close() {
    if (this.abort) this.abort.abort();
    this.abort = null;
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

  fail(err) {
    if (!this.error) this.error = err;
    this.wake();
  }

  /**
   * Stream the file from `offset` (0, or a segment header found by hopping) to its end, one request
   * at a time: a seek aborts the current one and starts another at the segment it needs.
   */
  start(offset) {
    if (this.abort) this.abort.abort();
    const ac = this.abort = new AbortController();
    const cs = this.cs;
    const st = this.stats;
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
      this.on.error(err);
    });
  }

  /** The current stream reached the end record or the cut. */
  ended() {
    const cs = this.cs;
    if (cs.complete) {
      this.on.ended(cs.segmentCount);
      return;
    }
    // cut off: the whole segments before the cut play; say what is missing
    const whole = cs.segments.filter((s) => s.start + SEGM_SIZE + s.body <= (this.source.size ?? Infinity));
    this.available = whole.length ? whole[whole.length - 1].stop : 0;
    this.stats.truncated = true;
    this.on.ended(null);
  }

  /** Make segment i's bytes arrive: wait for the running stream, or restart it at segment i. */
  async fetch(i, segFrames) {
    const cs = this.cs;
    const cutMsg = () => new FormatError(`${this.name}: frame ${i * segFrames} is not in the file's whole segments (${cs.tailError})`);
    if (this.available !== null && i * segFrames >= this.available) throw cutMsg();
    const ahead = () => cs.segments.filter((s) => s.start < cs.pos).length; // segments the stream has passed
    const near = this.streaming && i >= ahead() && i <= ahead() + 1;
    if (!near) {
      // hop from header to header (64 bytes each) up to segment i, then stream from it
      while (cs.segments.length <= i) {
        const last = cs.segments[cs.segments.length - 1];
        const at = last ? last.start + SEGM_SIZE + last.body : cs.restEnd;
        const h = parseSegmentHeader(await this.source.read(at, at + SEGM_SIZE), at, cs.segments.length, last ? last.stop : 0);
        this.stats.headerHops = (this.stats.headerHops || 0) + 1;
        this.stats.rangeRequests = this.source.requests;
        if (h.error || h.end) {
          cs.tailError = h.error || 'the end record comes first';
          throw cutMsg();
        }
        cs.segments[h.index] = h;
      }
      if (!this.raw.has(i)) this.start(cs.segments[i].start);
    }
    await this.waitFor(() => this.raw.has(i) || (!this.streaming && !this.raw.has(i) && cs.stopped));
    if (!this.raw.has(i)) throw cutMsg();
  }
}
