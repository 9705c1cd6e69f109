// The manifest of a .sgim stream read and checked (skingim/codec/manifest.py Manifest.from_json):
// what the player and the CPU decoder need from it, or a FormatError naming the first entry that is
// missing or malformed (an UnsupportedError for what the page cannot play).

import { FormatError, UnsupportedError } from '../errors.js';
import { basisInfo } from './basis.js';

export const FORMAT = 'skingim.sgim';
export const FORMAT_VERSION = 3;

/** Manifest lookup that names the missing key (manifest._get). */
export function get(m, ...keys) {
  let cur = m;
  for (const k of keys) {
    if (cur === null || typeof cur !== 'object' || !(k in cur)) throw new FormatError(`manifest lacks ${keys.join('.')}`);
    cur = cur[k];
  }
  return cur;
}

/** The corrections entry (stream.dt_fix) -> {member, step, domain, temporal} or null. */
function corrections(m, restDomain) {
  const fx = m.stream.dt_fix;
  if (!fx) return null;
  const domain = fx.domain || 'texel', prediction = fx.prediction || 'none';
  if (!['texel', 'vertex'].includes(domain)) throw new FormatError(`unknown correction domain ${fx.domain}`);
  if (restDomain === 'vertices' && domain !== 'vertex') throw new FormatError('a vertex-domain rest package needs vertex-domain corrections');
  if (!['none', 'previous-frame'].includes(prediction)) throw new FormatError(`unknown correction prediction ${fx.prediction}`);
  return { member: String(get(m, 'stream', 'dt_fix', 'member')), step: +fx.step, domain, temporal: prediction === 'previous-frame' };
}

/**
 * Manifest.from_json -> {manifest (the dict), restDomain "gim" | "vertices", connectivity, method,
 * centers, bones, frames, fps, segFrames, segCount, segMembers, dt (a DT video to decode), video,
 * fix (corrections or null), basis ({m, scales, member, coefs} or null), poses (the common pose
 * fields), offset, size (the quantization box)}.
 */
export function readManifest(m) {
  if (m.format !== FORMAT) throw new FormatError(`not a skingim animation stream (format ${m.format})`);
  if (m.format_version !== FORMAT_VERSION) {
    const old = m.format_version === 2 ? ' (version 2 streams are not segmented; encode the source again)' : '';
    throw new FormatError(`unsupported stream version ${m.format_version} (this player reads ${FORMAT_VERSION})${old}`);
  }
  const sk = get(m, 'skinning');
  if (!['lbs', 'dqs', 'orcs'].includes(sk.method)) throw new FormatError(`unknown skinning method ${sk.method}`);
  if (sk.method === 'orcs' && sk.centers !== 'texture') {
    throw new UnsupportedError('ORCS centers recomputed by the decoder (--centers recompute) are not supported by the player; encode with --centers texture');
  }
  const connectivity = m.connectivity || 'gim';
  if (!['gim', 'original'].includes(connectivity)) throw new FormatError(`unknown connectivity ${connectivity}`);
  const restDomain = m.rest_domain ?? 'gim';
  if (!['gim', 'vertices'].includes(restDomain)) throw new FormatError(`unknown rest domain ${restDomain}`);
  if (restDomain === 'vertices' && connectivity !== 'original') throw new FormatError('a vertex-domain rest package needs connectivity original');
  if (restDomain === 'vertices' && m.dt !== false) throw new FormatError('a vertex-domain rest package has no DT video, but the manifest asks for one');
  const segFrames = +get(m, 'segments', 'frames'), segCount = +get(m, 'segments', 'count'), frames = +get(m, 'video', 'frames');
  if (!(segFrames >= 1) || segCount !== Math.ceil(frames / segFrames)) {
    throw new FormatError(`manifest segments (${segCount} of ${segFrames} frames) do not cover the ${frames} frames`);
  }
  const poses = { ...get(m, 'stream', 'poses') };
  const posesMember = String(get(m, 'stream', 'poses', 'member'));
  delete poses.member;
  const basis = m.stream.basis != null ? { ...basisInfo(m.stream.basis), member: 'basis', coefs: m.stream.basis.coefs || 'coefs' } : null;
  const size = [].concat(get(m, 'model', 'size')).map(Number);
  while (size.length < 3) size.push(size[0]);
  return {
    manifest: m, restDomain, connectivity, method: sk.method, centers: sk.centers ?? null, bones: +get(m, 'skeleton', 'bones'),
    frames, fps: +(m.video.fps || 30), segFrames, segCount, segMembers: get(m, 'segments', 'members').map(String),
    dt: m.dt !== false, video: m.video, fix: corrections(m, restDomain), basis, poses, posesMember,
    offset: get(m, 'model', 'offset').map(Number), size,
  };
}
