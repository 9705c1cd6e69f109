// The seam table of the geometry image (skingim/codec/seam.py): the strip triangles that close the
// seams (first texel as differences, the other two relative to it) and the excluded cells (as
// differences), int32 little-endian, lzma.

import { unxz } from '../bytes.js';
import { FormatError } from '../errors.js';

/**
 * decode_seam -> {strip: Int32Array (3 nStrip) texel ids, excluded: Int32Array (nExc) cell ids};
 * every strip texel must be valid (`valid`: Uint8Array over the image's texels).
 */
export async function decodeSeam(data, nStrip, nExc, valid) {
  const raw = await unxz(data, 'seam table');
  if (raw.length !== 4 * (3 * nStrip + nExc)) throw new FormatError('seam table has the wrong size');
  const a = new Int32Array(raw.buffer.slice(raw.byteOffset, raw.byteOffset + raw.length));
  const strip = new Int32Array(3 * nStrip);
  let first = 0;
  for (let i = 0; i < nStrip; i++) {
    first += a[i];
    strip[3 * i] = first;
    strip[3 * i + 1] = first + a[nStrip + i];
    strip[3 * i + 2] = first + a[2 * nStrip + i];
  }
  for (const t of strip) if (t < 0 || t >= valid.length || !valid[t]) throw new FormatError('seam table refers to texels that are not valid');
  const excluded = new Int32Array(nExc);
  let acc = 0;
  for (let i = 0; i < nExc; i++) excluded[i] = acc += a[3 * nStrip + i];
  return { strip, excluded };
}
