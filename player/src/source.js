// Where the bytes come from: a URL (HTTP, with `Range` requests to start a stream at a segment or to
// read a lone segment header) or a local File (slices). The counterpart of the file object that
// skingim/container.py's ContainerReader seeks and reads.

import { FormatError } from './errors.js';

export class Source {
  constructor(src, name) {
    this.src = src;
    this.name = name;
    this.isUrl = typeof src === 'string';
    this.size = this.isUrl ? null : src.size;
    this.requests = 0; // range requests made after the first stream
  }

  /** A reader of the bytes from `offset` to the end; `signal` aborts it. */
  async stream(offset, signal) {
    if (!this.isUrl) return this.src.slice(offset).stream().getReader();
    const headers = offset > 0 ? { Range: `bytes=${offset}-` } : {};
    if (offset > 0) this.requests++;
    const res = await fetch(this.src, { headers, signal });
    if (!res.ok) throw new FormatError(`${this.name}: the server answered ${res.status} ${res.statusText}`);
    if (offset > 0 && res.status !== 206) throw new FormatError(`${this.name}: the server ignores Range requests (needed to seek)`);
    const cr = res.headers.get('Content-Range');
    if (cr && cr.includes('/')) this.size = +cr.split('/')[1];
    else if (offset === 0 && res.headers.get('Content-Length')) this.size = +res.headers.get('Content-Length');
    return res.body.getReader();
  }

  /** Bytes [start, end) (fewer at the end of the file). */
  async read(start, end) {
    if (!this.isUrl) return new Uint8Array(await this.src.slice(start, end).arrayBuffer());
    this.requests++;
    const res = await fetch(this.src, { headers: { Range: `bytes=${start}-${end - 1}` } });
    if (res.status === 416) return new Uint8Array(0);
    if (res.status !== 206) throw new FormatError(`${this.name}: the server answered ${res.status} to a Range request (needed to seek)`);
    return new Uint8Array(await res.arrayBuffer());
  }
}
