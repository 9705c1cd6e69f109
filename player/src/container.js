// The .sgim container, version 3 (docs/format.md; mirrors skingim/container.py's ContainerReader),
// read progressively: `push(chunk)` as bytes arrive. The rest package (header, manifest, rest
// members, REND) comes out once its CRCs and its rest digest verify; then each segment (SEGM header
// and its member records) comes out once the whole segment has arrived and its member CRCs and its
// digest (bound to the rest digest) verify. A stream can be restarted at any known segment header
// (`begin(offset)`), which is how the player seeks with an HTTP range request; `parseSegmentHeader`
// reads a lone 64-byte header, so the player can hop from header to header as the Python reader does.
//
// Digests are SHA-256 through SubtleCrypto (`crypto.subtle`, present in secure contexts: https,
// localhost, files); without it the CRCs are still checked and `digests` is false.

import { crc32, unxz, view } from './bytes.js';
import { FormatError } from './errors.js';

export const MAGIC = [0x89, 0x53, 0x47, 0x49, 0x4d, 0x0d, 0x0a, 0x1a];
export const VERSION_MAJOR = 4;
// majors read: 3 (the manifest member is JSON) and 4 (the manifest's JSON as one .xz stream)
export const VERSIONS_READ = [3, 4];
export const SECTION = { manifest: 0, rest: 1, stream: 2 };
export const HEADER_SIZE = 20;
export const REND_SIZE = 44;
export const SEGM_SIZE = 64;
export const SEND_SIZE = 52;
const REC_MIN = 24; // record header (16) + crc (4) + data crc (4), without name and data
const TAG = { MEMB: 0x424d454d, SEND: 0x444e4553, REND: 0x444e4552, SEGM: 0x4d474553 }; // little-endian

const HAVE_SUBTLE = typeof crypto !== 'undefined' && !!crypto.subtle;

/** SHA-256 of the concatenated byte arrays (null without SubtleCrypto). */
export async function sha256(...parts) {
  if (!HAVE_SUBTLE) return null;
  let n = 0;
  for (const p of parts) n += p.length;
  const all = new Uint8Array(n);
  let o = 0;
  for (const p of parts) { all.set(p, o); o += p.length; }
  return new Uint8Array(await crypto.subtle.digest('SHA-256', all));
}

function same(a, b) {
  if (a.length !== b.length) return false;
  for (let i = 0; i < a.length; i++) if (a[i] !== b[i]) return false;
  return true;
}

/**
 * One member record at b[off..len) (absolute file position `at`): null while incomplete, else
 * {name, section, data (a copy), total}. Throws on a bad record (checksums, layout).
 */
function parseRecord(fail, b, off, len, at) {
  if (len - off < 16) return null;
  const dv = view(b.subarray(off, len));
  if (dv.getUint32(0, true) !== TAG.MEMB) fail(`bad record tag at byte ${at} (corrupted)`);
  const section = dv.getUint8(4);
  const L = dv.getUint16(6, true);
  const N = Number(dv.getBigUint64(8, true));
  if (len - off < 20 + L) return null;
  if (crc32(b.subarray(off, off + 16 + L)) !== dv.getUint32(16 + L, true)) fail(`record header at byte ${at} fails its checksum (corrupted)`);
  if (L < 1 || dv.getUint8(5) !== 0 || section > 2) fail(`record at byte ${at}: bad section ${section} / reserved ${dv.getUint8(5)}`);
  let name;
  try {
    name = new TextDecoder('utf-8', { fatal: true }).decode(b.subarray(off + 16, off + 16 + L));
  } catch {
    fail(`record at byte ${at}: member name is not UTF-8`);
  }
  const total = REC_MIN + L + N;
  if (len - off < total) return { name, section, partial: true };
  const start = off + 20 + L;
  const data = b.slice(start, start + N);
  if (crc32(data) !== view(b.subarray(start + N, start + N + 4)).getUint32(0, true)) fail(`member ${name} fails its checksum (corrupted)`);
  return { name, section, data, total };
}

/**
 * A segment header (64 bytes at file position `at`) -> {index, first, frames, members, body,
 * digest, start, bytes} or {error: why the segments end here} (as ContainerReader._scan_segments:
 * a cut or corrupted header ends the readable part of the file, it is not an error of the file).
 */
export function parseSegmentHeader(h, at, index, first) {
  if (h.length < 4) return { error: 'cut' };
  const dv = view(h);
  const tag = dv.getUint32(0, true);
  if (tag === TAG.SEND) return { end: true };
  if (tag !== TAG.SEGM) return { error: `bad record tag at byte ${at} (corrupted)` };
  if (h.length < SEGM_SIZE) return { error: `file ends inside the header of segment ${index}` };
  if (crc32(h.subarray(0, 60)) !== dv.getUint32(60, true)) return { error: `header of segment ${index} fails its checksum (corrupted)` };
  const seg = {
    index: dv.getUint32(4, true), first: dv.getUint32(8, true), frames: dv.getUint32(12, true),
    members: dv.getUint32(16, true), body: Number(dv.getBigUint64(20, true)), digest: h.slice(28, 60),
    start: at, fields: h.slice(4, 28),
  };
  if (seg.index !== index || seg.first !== first || seg.frames < 1) {
    return { error: `segment header at byte ${at} is out of order (number ${seg.index}, frames ${seg.first}:${seg.first + seg.frames})` };
  }
  seg.stop = seg.first + seg.frames;
  return seg;
}

export class ContainerStream {
  /**
   * @param {string} path name used in messages
   * @param {number|null} fileSize the file's size when known (checked against the end record)
   */
  constructor(path, fileSize = null) {
    this.path = path;
    this.fileSize = fileSize;
    this.buf = new Uint8Array(1 << 16);
    this.base = 0; // file offset of buf[0]
    this.len = 0; // bytes in buf
    this.pos = 0; // file offset of the next unparsed structure
    this.received = 0; // bytes received over all streams
    this.manifest = null;
    this.manifestRaw = null; // the manifest member's bytes until the rest package is verified
    this.major = null;
    this.restMembers = new Map(); // name -> data (rest section)
    this.restEnd = null; // file offset after REND, once the rest package verified
    this.restDigest = null;
    this.digests = HAVE_SUBTLE;
    this.headerDone = false;
    this.segments = []; // headers known so far (index order), {index, first, frames, start, body, digest, ...}
    this.stopped = false; // this stream met the end record or the cut
    this.complete = false;
    this.tailError = null;
    this.onRest = null; // () => void, once the rest package verified
    this.onSegment = null; // async (header, Map name -> data) once a segment verified
  }

  fail(msg) {
    throw new FormatError(`${this.path}: ${msg}`);
  }

  /** Restart at file offset `offset` (0, or a known segment header's start). */
  begin(offset) {
    this.gen = (this.gen || 0) + 1; // a push of the previous stream still awaiting a digest drops out
    this.base = this.pos = offset;
    this.len = 0;
    this.stopped = false;
  }

  async push(chunk) {
    this.received += chunk.length;
    if (this.len + chunk.length > this.buf.length) {
      let cap = this.buf.length;
      while (cap < this.len + chunk.length) cap *= 2;
      const nb = new Uint8Array(cap);
      nb.set(this.buf.subarray(0, this.len));
      this.buf = nb;
    }
    this.buf.set(chunk, this.len);
    this.len += chunk.length;
    if (this.restEnd === null) {
      if (!this.parseRest()) return;
      await this.finishRest();
    }
    await this.parseSegments();
  }

  /** Header, manifest and rest records, up to REND (synchronous CRC checks). True once REND is in. */
  parseRest() {
    const b = this.buf;
    const fail = (m) => this.fail(m);
    if (!this.headerDone) {
      if (this.len >= 8 || this.len > 0) {
        for (let i = 0; i < Math.min(8, this.len); i++) if (b[i] !== MAGIC[i]) this.fail('not a .sgim file (wrong magic)');
      }
      if (this.len < HEADER_SIZE) return false;
      const dv = view(b.subarray(0, HEADER_SIZE));
      if (crc32(b.subarray(0, 16)) !== dv.getUint32(16, true)) this.fail('header fails its checksum (corrupted)');
      const major = dv.getUint16(8, true), minor = dv.getUint16(10, true);
      if (major === 1 || major === 2) this.fail(`container version ${major}.${minor} has no segments (this player reads ${VERSIONS_READ.map((v) => `${v}.x`).join(' and ')}); encode the source again`);
      if (!VERSIONS_READ.includes(major)) this.fail(`unsupported container version ${major}.${minor} (this player reads ${VERSIONS_READ.map((v) => `${v}.x`).join(' and ')})`);
      this.major = major;
      if (dv.getUint32(12, true) !== 0) this.fail('header flags are not 0');
      this.headerDone = true;
      this.pos = HEADER_SIZE;
    }
    while (this.len - this.pos >= 4) {
      const dv = view(b.subarray(this.pos, this.len));
      if (dv.getUint32(0, true) === TAG.REND) {
        if (this.len - this.pos < REND_SIZE) return false;
        if (crc32(b.subarray(this.pos, this.pos + 40)) !== dv.getUint32(40, true)) this.fail('rest-end record fails its checksum (corrupted)');
        const count = dv.getUint32(4, true);
        if (count !== this.restMembers.size) this.fail(`rest-end record counts ${count} members, found ${this.restMembers.size}`);
        this.rendPos = this.pos;
        return true;
      }
      const r = parseRecord(fail, b, this.pos, this.len, this.pos);
      if (!r) return false;
      if (this.manifestRaw === null && (r.section !== SECTION.manifest || r.name !== 'manifest')) this.fail('the first member must be the manifest, and only the first');
      if (this.manifestRaw !== null && r.section === SECTION.manifest) this.fail('the first member must be the manifest, and only the first');
      if (r.section === SECTION.stream) this.fail(`member ${r.name}: stream member before the rest-end record`);
      if (this.restMembers.has(r.name) || (this.manifestRaw !== null && r.name === 'manifest')) this.fail(`duplicate member ${r.name}`);
      if (r.partial) return false;
      this.pos += r.total;
      if (r.section === SECTION.manifest) {
        this.manifestRaw = r.data.slice(); // read in finishRest (version 4: an xz stream)
      } else {
        this.restMembers.set(r.name, r.data);
      }
    }
    return false;
  }

  /** The manifest member's bytes -> the manifest object (FormatError naming what is wrong). */
  async readManifest(raw) {
    const text = this.major >= 4 ? await unxz(raw, 'manifest') : raw;
    let m;
    try {
      m = JSON.parse(new TextDecoder('utf-8', { fatal: true }).decode(text));
    } catch (exc) {
      this.fail(`manifest is not valid JSON (${exc.message})`);
    }
    if (typeof m !== 'object' || m === null || Array.isArray(m)) this.fail('manifest is not a JSON object');
    if (m.manifest_version !== 1) this.fail(`unsupported manifest_version ${m.manifest_version} (this player: 1)`);
    return m;
  }

  async finishRest() {
    const b = this.buf;
    const p = this.rendPos;
    const digest = b.slice(p + 8, p + 40);
    const got = await sha256(b.subarray(0, p + 8)); // every byte before REND, then REND bytes 0..7
    if (got && !same(got, digest)) this.fail('rest digest does not match (a member copied from another file, a member dropped, or the manifest edited)');
    try {
      this.manifest = await this.readManifest(this.manifestRaw);
    } catch (exc) {
      if (exc instanceof FormatError && !exc.message.startsWith(this.path)) this.fail(exc.message);
      throw exc;
    }
    const need = this.manifest.members || [];
    if (!Array.isArray(need)) this.fail("manifest 'members' is not a list");
    const missing = need.filter((n) => !this.restMembers.has(n));
    if (missing.length) this.fail(`missing member(s) ${missing.join(', ')} listed in the manifest`);
    this.restDigest = digest;
    this.restEnd = p + REND_SIZE;
    this.pos = this.restEnd;
    this.compact();
    if (this.onRest) this.onRest();
  }

  /** Drop the bytes before `pos`. */
  compact() {
    const d = this.pos - this.base;
    if (d <= 0) return;
    this.buf.copyWithin(0, d, this.len);
    this.len -= d;
    this.base = this.pos;
  }

  where() {
    const n = this.segments.filter((s) => s.start < this.pos).length;
    return n ? `after segment ${n - 1}` : 'after the rest package';
  }

  stop(error) {
    this.stopped = true;
    if (error) this.tailError = error;
  }

  async parseSegments() {
    const gen = this.gen;
    while (gen === this.gen && !this.stopped && this.len - (this.pos - this.base) >= 4) {
      const off = this.pos - this.base;
      const b = this.buf.subarray(off, this.len);
      const index = this.segments.filter((s) => s.start < this.pos).length;
      const prev = index ? this.segments[index - 1] : null;
      if (view(b).getUint32(0, true) === TAG.SEND) {
        if (b.length < SEND_SIZE) return;
        await this.endRecord(b.subarray(0, SEND_SIZE), index);
        return;
      }
      const h = parseSegmentHeader(b.subarray(0, Math.min(SEGM_SIZE, b.length)), this.pos, index, prev ? prev.stop : 0);
      if (h.error) {
        if (h.error.startsWith('file ends inside the header')) return; // wait for more bytes
        this.stop(`${h.error}, ${this.where()}`);
        return;
      }
      const known = this.segments[index];
      if (known && (known.start !== h.start || known.body !== h.body || !same(known.digest, h.digest))) {
        this.fail(`segment ${index} header changed between two reads (the file changed)`);
      }
      if (!known) this.segments[index] = h;
      if (b.length < SEGM_SIZE + h.body) return;
      // verify (and mark verified) the header object kept in `segments`: a segment that arrives in
      // several chunks has its header parsed again on each, and the page waits on that flag
      const members = await this.verifySegment(this.segments[index], b.subarray(SEGM_SIZE, SEGM_SIZE + h.body));
      if (gen !== this.gen) return; // restarted elsewhere meanwhile (a seek)
      this.pos += SEGM_SIZE + h.body;
      this.compact();
      if (this.onSegment) await this.onSegment(this.segments[index], members);
    }
  }

  /** Check a whole segment's records and digest -> Map of its member names -> data. */
  async verifySegment(h, body) {
    const members = new Map();
    const fail = (m) => this.fail(m);
    let off = 0;
    while (off < body.length) {
      const r = parseRecord(fail, body, off, body.length, h.start + SEGM_SIZE + off);
      if (!r || r.partial) this.fail(`segment ${h.index}: a member runs past the segment`);
      if (r.section !== SECTION.stream || members.has(r.name) || this.restMembers.has(r.name) || r.name === 'manifest') {
        this.fail(`segment ${h.index}: member ${r.name} is not a new stream member`);
      }
      members.set(r.name, r.data);
      off += r.total;
    }
    if (members.size !== h.members) this.fail(`segment ${h.index} holds ${members.size} members, its header ${h.members}`);
    const got = await sha256(this.restDigest, body, h.fields);
    if (got && !same(got, h.digest)) this.fail(`segment ${h.index} (frames ${h.first}:${h.stop}) fails its digest (corrupted, or copied from another file)`);
    h.verified = true;
    return members;
  }

  async endRecord(e, count) {
    const dv = view(e);
    if (crc32(e.subarray(0, 48)) !== dv.getUint32(48, true)) {
      this.stop(`end record ${this.where()} is corrupted`);
      return;
    }
    const size = Number(dv.getBigUint64(8, true));
    const end = this.pos + SEND_SIZE;
    if (size !== end || (this.fileSize !== null && size !== this.fileSize)) this.fail(`file size ${this.fileSize ?? end} differs from the recorded ${size} (padded or damaged)`);
    if (dv.getUint32(4, true) !== count) this.fail(`end record counts ${dv.getUint32(4, true)} segments, found ${count}`);
    const got = await sha256(this.restDigest, ...this.segments.slice(0, count).map((s) => s.digest));
    if (got && !same(got, e.subarray(16, 48))) this.fail('end digest does not match the segment digests (a segment from another file or a dropped segment)');
    this.pos = end;
    this.complete = true;
    this.segmentCount = count;
    this.stop(null);
  }

  /** The stream's bytes have all arrived (EOF of the current request). */
  finish() {
    if (this.restEnd === null) {
      if (!this.headerDone) this.fail(`truncated file (${this.received} bytes, not even a header)`);
      this.fail(`truncated file (${this.base + this.len} bytes; the rest package is incomplete)`);
    }
    if (this.complete) {
      if (this.base + this.len > this.pos) this.fail(`${this.base + this.len - this.pos} bytes of trailing garbage after the end record`);
      return;
    }
    if (this.stopped) return;
    const index = this.segments.filter((s) => s.start < this.pos).length;
    const at = this.base + this.len;
    const h = this.segments[index];
    if (at === this.pos) this.stop(`file ends ${this.where()} (truncated at byte ${at}, no end record)`);
    else if (h && at > h.start + SEGM_SIZE) this.stop(`file ends inside segment ${index} (frames ${h.first}:${h.stop}; truncated at byte ${at})`);
    else this.stop(`file ends inside the header of segment ${index} (truncated at byte ${at})`);
  }
}
