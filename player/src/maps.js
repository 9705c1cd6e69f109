// Skinning maps (skingim/skinning/maps.py): the ISM packs 4 bone indices of q = 3*bits/4 bits into
// the 3 channels (channel 0 least significant), the WSM stores r * w_r (r = 2, 3, 4) quantized to
// the channel depth, the largest weight being 1 minus the others. The player uploads both maps as
// they are (integer textures) and unpacks them in the vertex shader (`MAPS_GLSL`); `decodeIsm` is
// the same unpacking on the CPU, used to check the indices against the skeleton at load time.

import { FormatError } from './errors.js';

/** decode_ism on channel planes -> Int32Array (n*4) of bone indices. */
export function decodeIsm(planes, bits) {
  const n = planes[0].length;
  const q = (3 * bits) / 4;
  const mask = 2 ** q - 1;
  const out = new Int32Array(4 * n);
  for (let i = 0; i < n; i++) {
    // up to 48 bits: exact in a float64
    const packed = planes[0][i] + planes[1][i] * 2 ** bits + planes[2][i] * 2 ** (2 * bits);
    for (let s = 0; s < 4; s++) out[4 * i + s] = Math.floor(packed / 2 ** (q * s)) & mask;
  }
  return out;
}

/** decode_wsm's validity check: stored weights may not sum above one. */
export function checkWsm(planes, bits) {
  const L = 2 ** bits - 1;
  for (let i = 0; i < planes[0].length; i++) {
    const rest = planes[0][i] / (2 * L) + planes[1][i] / (3 * L) + planes[2][i] / (4 * L);
    if (1 - rest < 0) throw new FormatError(`not a ${bits}-bit weight skinning map: stored weights sum above one`);
  }
}

/** GLSL: ivec4 bone indices and vec4 weights of a texel from the two uvec4 map texels. */
export const MAPS_GLSL = `
uniform int u_mapBits;
ivec4 ismIndices(uvec4 c) {
  if (u_mapBits == 8) {
    uint p = c.r | (c.g << 8u) | (c.b << 16u);
    return ivec4(int(p & 63u), int((p >> 6u) & 63u), int((p >> 12u) & 63u), int((p >> 18u) & 63u));
  }
  uint lo = c.r | (c.g << 16u);
  uint hi = c.b;
  return ivec4(int(lo & 4095u), int((lo >> 12u) & 4095u), int(((lo >> 24u) | (hi << 8u)) & 4095u),
               int((hi >> 4u) & 4095u));
}
vec4 wsmWeights(uvec4 c) {
  float L = u_mapBits == 8 ? 255.0 : 65535.0;
  vec3 r = vec3(c.rgb) / (L * vec3(2.0, 3.0, 4.0));
  return vec4(1.0 - r.x - r.y - r.z, r);
}
`;
