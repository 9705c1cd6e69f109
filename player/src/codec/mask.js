// The valid mask of the geometry image's chart rows (skingim/codec/mask.py): the h x w texels'
// validity as packed bits, most significant first, lzma.

import { unxz } from '../bytes.js';
import { FormatError } from '../errors.js';

/** decode_mask: lzma packed bits (MSB first) -> Uint8Array (h w) of 0/1, raster order. */
export async function decodeMask(data, h, w) {
  const bits = await unxz(data, 'valid mask');
  if (bits.length !== Math.ceil((h * w) / 8)) throw new FormatError('valid mask has the wrong size');
  const out = new Uint8Array(h * w);
  for (let i = 0; i < h * w; i++) out[i] = (bits[i >> 3] >> (7 - (i & 7))) & 1;
  return out;
}
