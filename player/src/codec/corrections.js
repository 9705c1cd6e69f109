// The closed-loop corrections of a segment (skingim/codec/corrections.py, member dt_fix): per frame
// the ids (texels or output vertices) whose decoded error exceeds the encoder's threshold and their
// corrections on a grid of `step`; the k counts, the id deltas, the x / y / z values, zigzag in four
// byte planes, lzma; with "previous-frame" prediction a value is relative to the same id's value in
// the frame before when that id was corrected there too.

import { unxz } from '../bytes.js';
import { FormatError } from '../errors.js';

/**
 * Corrections.frames: the dt_fix member -> per frame {ids: Int32Array, values: Float32Array (3 per id)}.
 * The whole member is small (16 bytes per correction), so every frame is decoded at once; with
 * "previous-frame" prediction each value is relative to the same id's value in the frame before.
 */
export async function decodeFixes(data, k, nv, step, temporal) {
  const raw = await unxz(data, 'DT corrections');
  if (raw.length % 4) throw new FormatError('DT corrections have a bad size');
  const N = raw.length / 4;
  const val = (i) => {
    const z = raw[i] * 16777216 + (raw[N + i] << 16) + (raw[2 * N + i] << 8) + raw[3 * N + i];
    return z & 1 ? -((z + 1) / 2) : z / 2;
  };
  if (N < k) throw new FormatError('DT corrections are inconsistent with the frame count');
  const counts = [];
  let T = 0;
  for (let f = 0; f < k; f++) { const c = val(f); if (c < 0) throw new FormatError('DT corrections are inconsistent with the frame count'); counts.push(c); T += c; }
  if (N !== k + 4 * T) throw new FormatError('DT corrections are inconsistent with the frame count');
  const prev = temporal ? new Float64Array(3 * nv) : null;
  const has = temporal ? new Uint8Array(nv) : null;
  let last = new Int32Array(0);
  const frames = [];
  let pos = 0;
  for (const c of counts) {
    const ids = new Int32Array(c);
    const v = new Float64Array(3 * c);
    let acc = 0;
    for (let j = 0; j < c; j++) {
      acc += val(k + pos + j);
      if (acc < 0 || acc >= nv) throw new FormatError('DT corrections refer to texels outside the image');
      ids[j] = acc;
    }
    const base = k + T + pos;
    for (let a = 0; a < 3; a++) for (let j = 0; j < c; j++) v[3 * j + a] = val(base + a * T + j);
    if (temporal) {
      for (let j = 0; j < c; j++) if (has[ids[j]]) for (let a = 0; a < 3; a++) v[3 * j + a] += prev[3 * ids[j] + a];
      for (const i of last) has[i] = 0;
      for (let j = 0; j < c; j++) { has[ids[j]] = 1; for (let a = 0; a < 3; a++) prev[3 * ids[j] + a] = v[3 * j + a]; }
      last = ids;
    }
    pos += c;
    const values = new Float32Array(3 * c);
    for (let i = 0; i < 3 * c; i++) values[i] = v[i] * step;
    frames.push({ ids, values });
  }
  return frames;
}
