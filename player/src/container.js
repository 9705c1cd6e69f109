// The .sgim container (docs/format.md; mirrors skingim/container.py's ContainerReader), read
// progressively: `push(chunk)` as bytes arrive, members come out as soon as their record is complete
// and its checksums verify. `finish()` checks the end record once the whole file has arrived.

import { crc32, view } from './bytes.js';
import { FormatError } from './errors.js';

export const MAGIC = [0x89, 0x53, 0x47, 0x49, 0x4d, 0x0d, 0x0a, 0x1a];
export const VERSION_MAJOR = 1;
export const SECTION = { manifest: 0, rest: 1, stream: 2 };
const HEADER_SIZE = 20;
const END_SIZE = 20;
const REC_MIN = 24; // record header (16) + crc (4) + data crc (4), without name and data
const TAG_MEMB = 0x424d454d; // "MEMB" little-endian
const TAG_SEND = 0x444e4553; // "SEND"

export class ContainerParser {
  /**
   * @param {string} path name used in messages
   * @param {(member: {name, section, data: Uint8Array}) => void} onMember
   * @param {(member: {name, section, data: Uint8Array}) => void} onPartial the bytes of the
   *   member being received so far (not yet verified; a view that the next push may invalidate)
   */
  constructor(path, onMember, onPartial = null) {
    this.path = path;
    this.onMember = onMember;
    this.onPartial = onPartial;
    this.buf = new Uint8Array(1 << 16);
    this.len = 0; // bytes received
    this.pos = 0; // start of the next unparsed structure
    this.headerDone = false;
    this.ended = false;
    this.members = new Map(); // name -> {section, offset, size}
    this.manifest = null;
    this.lastSection = -1;
    this.restBytes = 0; // header + manifest + rest records
  }

  fail(msg) {
    throw new FormatError(`${this.path}: ${msg}`);
  }

  push(chunk) {
    if (this.len + chunk.length > this.buf.length) {
      let cap = this.buf.length;
      while (cap < this.len + chunk.length) cap *= 2;
      const nb = new Uint8Array(cap);
      nb.set(this.buf.subarray(0, this.len));
      this.buf = nb;
    }
    this.buf.set(chunk, this.len);
    this.len += chunk.length;
    this.parse();
  }

  parse() {
    const b = this.buf;
    if (!this.headerDone) {
      if (this.len < HEADER_SIZE) return;
      for (let i = 0; i < 8; i++) if (b[i] !== MAGIC[i]) this.fail('not a .sgim file (wrong magic)');
      const dv = view(b.subarray(0, HEADER_SIZE));
      if (crc32(b.subarray(0, 16)) !== dv.getUint32(16, true)) this.fail('header checksum mismatch');
      const major = dv.getUint16(8, true);
      if (major !== VERSION_MAJOR) this.fail(`unsupported container version ${major}.${dv.getUint16(10, true)}`);
      if (dv.getUint32(12, true) !== 0) this.fail('header flags are not 0');
      this.headerDone = true;
      this.pos = HEADER_SIZE;
    }
    while (!this.ended && this.len - this.pos >= 4) {
      const dv = view(b.subarray(this.pos, this.len));
      const tag = dv.getUint32(0, true);
      if (tag === TAG_SEND) {
        if (this.len - this.pos < END_SIZE) return;
        if (crc32(b.subarray(this.pos, this.pos + 16)) !== dv.getUint32(16, true)) this.fail('end record checksum mismatch');
        const count = dv.getUint32(4, true);
        const size = Number(dv.getBigUint64(8, true));
        if (count !== this.members.size) this.fail(`end record counts ${count} members, the file holds ${this.members.size}`);
        if (size !== this.pos + END_SIZE) this.fail(`end record states ${size} bytes, the records end at ${this.pos + END_SIZE}`);
        this.ended = true;
        this.endPos = this.pos + END_SIZE;
        return;
      }
      if (tag !== TAG_MEMB) this.fail(`bad record tag at byte ${this.pos}`);
      if (this.len - this.pos < 16) return;
      const section = dv.getUint8(4);
      const L = dv.getUint16(6, true);
      const N = Number(dv.getBigUint64(8, true));
      if (this.len - this.pos < 20 + L) return;
      if (crc32(b.subarray(this.pos, this.pos + 16 + L)) !== dv.getUint32(16 + L, true)) {
        this.fail(`record header checksum mismatch at byte ${this.pos}`);
      }
      if (L < 1 || dv.getUint8(5) !== 0 || section > 2) this.fail(`malformed record header at byte ${this.pos}`);
      const name = new TextDecoder().decode(b.subarray(this.pos + 16, this.pos + 16 + L));
      if (this.manifest === null && (section !== SECTION.manifest || name !== 'manifest')) {
        this.fail('the first record is not the manifest');
      }
      if (this.manifest !== null && section === SECTION.manifest) this.fail('a second manifest record');
      if (section < this.lastSection) this.fail(`member ${name} breaks the section order`);
      if (this.members.has(name)) this.fail(`duplicate member ${name}`);
      const total = REC_MIN + L + N;
      const start = this.pos + 20 + L;
      if (this.len - this.pos < total) { // wait for the data; a streaming consumer may read ahead
        if (this.onPartial && this.len > start) this.onPartial({ name, section, data: b.subarray(start, Math.min(this.len, start + N)) });
        return;
      }
      const data = b.slice(start, start + N);
      if (crc32(data) !== view(b.subarray(start + N, start + N + 4)).getUint32(0, true)) {
        this.fail(`member ${name}: data checksum mismatch`);
      }
      if (section === SECTION.stream && this.lastSection <= SECTION.rest) this.restBytes = this.pos;
      this.lastSection = section;
      this.pos += total;
      if (section === SECTION.manifest) {
        let m;
        try {
          m = JSON.parse(new TextDecoder('utf-8', { fatal: true }).decode(data));
        } catch (exc) {
          this.fail(`manifest is not JSON (${exc.message})`);
        }
        if (typeof m !== 'object' || m === null || Array.isArray(m)) this.fail('manifest is not a JSON object');
        if (m.manifest_version !== 1) this.fail(`unknown manifest_version ${m.manifest_version}`);
        this.manifest = m;
      } else {
        this.members.set(name, { section, size: N });
      }
      this.onMember({ name, section, data });
    }
  }

  /** Called once every byte has arrived: the file must end with its end record. */
  finish() {
    if (!this.headerDone) this.fail(`truncated file (${this.len} bytes, not even a header)`);
    if (!this.ended) this.fail(`truncated file (${this.len} bytes; the last record or the end record is missing)`);
    if (this.len !== this.endPos) this.fail(`${this.len - this.endPos} bytes of trailing garbage after the end record`);
    const need = this.manifest.members || [];
    for (const n of need) if (!this.members.has(n)) this.fail(`member ${n} is missing`);
  }
}
