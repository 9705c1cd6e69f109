// GLSL of the player: Algorithm 1 per vertex (the frame loop of skingim/codec/decoder.py, and of
// codec/decoder.js on the CPU), one vertex shader per rest domain over the same skinning kernels.
// Rest domain "gim" (GIM_VERTEX_SHADER): a texel's position is its 16-bit rest position (MCGIM)
// skinned by its 4 bones (ISM / WSM, LBS / DQS / ORCS with the centers texture), plus the frame's
// DT value (D - 0.5) * 2 s_k, plus its closed-loop correction; an output vertex of connectivity
// "original" is the fixed combination of three such texels (vertex map), plus its own correction.
// Rest domain "vertices" (VERTICES_VERTEX_SHADER): no texels, each input vertex carries its rest
// position, 4 bones and weights (and ORCS center) as vertex attributes and is skinned by the same
// kernels, plus its correction. The program draws the mesh and, with transform feedback, reads back
// the positions it computed (v_pos) for the tests.

/** GLSL: ivec4 bone indices and vec4 weights of a texel from the two uvec4 map texels
 * (codec/maps.js decodeIsm / decodeWsm on the GPU). */
const MAPS_GLSL = `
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

// The skinning kernels and the output of both rest domains' vertex shaders.
const COMMON_GLSL = `#version 300 es
precision highp float;
precision highp int;
precision highp usampler2D;
precision highp sampler2D;

uniform sampler2D u_pose;     // 4 b x 1 RGBA32F: rows [R | T] and the quaternion (w, x, y, z) of each bone
uniform sampler2D u_fix;      // RGBA32F corrections: W x H (texel domain) or u_fixW wide (vertex domain)
uniform int u_method;         // 0 lbs, 1 dqs, 2 orcs
uniform int u_fixDomain;      // 0 none, 1 texel, 2 vertex
uniform int u_fixW;
uniform vec3 u_offset;
uniform vec3 u_size;
uniform mat4 u_mvp;

in vec2 a_uv;                 // surface (original.surface): UV set 0,
in vec4 a_color;              // COLOR_0 (1, 1, 1, 1 without)

out vec3 v_pos;
out vec2 v_uv;
out vec4 v_color;

vec4 poseRow(int bone, int r) { return texelFetch(u_pose, ivec2(4 * bone + r, 0), 0); }

vec4 qmul(vec4 a, vec4 b) {
  return vec4(a.x * b.x - dot(a.yzw, b.yzw), a.x * b.yzw + b.x * a.yzw + cross(a.yzw, b.yzw));
}
vec3 qrot(vec4 q, vec3 v) {
  vec3 t = 2.0 * cross(q.yzw, v);
  return v + q.x * t + cross(q.yzw, t);
}
vec3 blendAffine(ivec4 idx, vec4 w, vec3 X) {
  vec4 r0 = vec4(0.0), r1 = vec4(0.0), r2 = vec4(0.0);
  for (int i = 0; i < 4; i++) {
    r0 += w[i] * poseRow(idx[i], 0);
    r1 += w[i] * poseRow(idx[i], 1);
    r2 += w[i] * poseRow(idx[i], 2);
  }
  return vec3(dot(r0.xyz, X) + r0.w, dot(r1.xyz, X) + r1.w, dot(r2.xyz, X) + r2.w);
}

// skinned rest position X with bones idx, weights w (and ORCS center C); ref is the slot whose
// bone quaternion sets the ORCS hemisphere (the dominant bone)
vec3 skin(vec3 X, ivec4 idx, vec4 w, vec3 C, int ref) {
  if (u_method == 0) return blendAffine(idx, w, X);
  if (u_method == 1) {
    int dom = 0;                       // the dominant (largest-weight) bone sets the hemisphere
    for (int i = 1; i < 4; i++) if (w[i] > w[dom]) dom = i;
    vec4 qd = poseRow(idx[dom], 3);
    vec4 b0 = vec4(0.0), be = vec4(0.0);
    for (int i = 0; i < 4; i++) {
      vec4 q = poseRow(idx[i], 3);
      vec3 T = vec3(poseRow(idx[i], 0).w, poseRow(idx[i], 1).w, poseRow(idx[i], 2).w);
      vec4 qe = 0.5 * qmul(vec4(0.0, T), q);
      float sw = dot(q, qd) < 0.0 ? -w[i] : w[i];
      b0 += sw * q;
      be += sw * qe;
    }
    float n = max(length(b0), 1e-30);
    b0 /= n;
    be /= n;
    vec4 c = vec4(b0.x, -b0.yzw);
    return qrot(b0, X) + 2.0 * qmul(be, c).yzw;
  }
  vec4 q0 = poseRow(idx[ref], 3);
  vec4 qb = vec4(0.0);
  for (int i = 0; i < 4; i++) {
    vec4 q = poseRow(idx[i], 3);
    qb += (dot(q, q0) < 0.0 ? -w[i] : w[i]) * q;
  }
  qb /= max(length(qb), 1e-30);
  return qrot(qb, X - C) + blendAffine(idx, w, C);
}

`;

// Rest domain "gim": the texels of the geometry image (MCGIM, ISM / WSM, CoR textures), the DT frame
// and the texel corrections; an output vertex is one texel (connectivity "gim") or the vertex map's
// combination of three (connectivity "original").
export const GIM_VERTEX_SHADER = `${COMMON_GLSL}
uniform usampler2D u_mcgim;   // W x H RGBA16UI: 16-bit rest positions, alpha = valid
uniform usampler2D u_ism;     // W x H RGBA16UI: index skinning map
uniform usampler2D u_wsm;     // W x H RGBA16UI: weight skinning map
uniform usampler2D u_cor;     // W x H RGBA16UI: ORCS centers (16-bit, same box)
uniform usampler2D u_dt;      // pw x 3 ph R16UI: the frame's DT, x / y / z planes stacked
uniform int u_W;
uniform int u_useDT;
uniform int u_dtPH;
uniform float u_dtMax;
uniform vec3 u_dtScale;       // s_k of the frame
uniform int u_original;       // 1: three texels and coefficients per vertex

in ivec3 a_texel;             // linear texel indices y * W + x
in vec3 a_bary;
${MAPS_GLSL}
vec3 texelPosition(int t) {
  ivec2 p = ivec2(t % u_W, t / u_W);
  vec3 X = vec3(texelFetch(u_mcgim, p, 0).rgb) / 65535.0 * u_size + u_offset;
  ivec4 idx = ismIndices(texelFetch(u_ism, p, 0));
  vec4 w = wsmWeights(texelFetch(u_wsm, p, 0));
  vec3 C = u_method == 2 ? vec3(texelFetch(u_cor, p, 0).rgb) / 65535.0 * u_size + u_offset : vec3(0.0);
  vec3 s = skin(X, idx, w, C, 0);   // the WSM stores the largest weight in slot 0
  if (u_useDT == 1) {
    vec3 D = vec3(float(texelFetch(u_dt, ivec2(p.x, p.y), 0).r),
                  float(texelFetch(u_dt, ivec2(p.x, p.y + u_dtPH), 0).r),
                  float(texelFetch(u_dt, ivec2(p.x, p.y + 2 * u_dtPH), 0).r)) / u_dtMax;
    s += (D - 0.5) * (2.0 * u_dtScale);
  }
  if (u_fixDomain == 1) s += texelFetch(u_fix, p, 0).xyz;
  return s;
}

void main() {
  vec3 P;
  if (u_original == 1) {
    P = a_bary.x * texelPosition(a_texel.x);
    if (a_bary.y != 0.0) P += a_bary.y * texelPosition(a_texel.y);
    if (a_bary.z != 0.0) P += a_bary.z * texelPosition(a_texel.z);
  } else {
    P = texelPosition(a_texel.x);
  }
  if (u_fixDomain == 2) P += texelFetch(u_fix, ivec2(gl_VertexID % u_fixW, gl_VertexID / u_fixW), 0).xyz;
  v_pos = P;
  v_uv = a_uv;
  v_color = a_color;
  gl_Position = u_mvp * vec4(P, 1.0);
}
`;

// Rest domain "vertices": each input vertex skinned from its own attributes, then its correction.
export const VERTICES_VERTEX_SHADER = `${COMMON_GLSL}
in vec3 a_rest;               // rest position,
in ivec4 a_bones;             // bone indices,
in vec4 a_weights;            // weights (sum one)
in vec3 a_center;             // and ORCS center of the vertex

void main() {
  int dom = 0;                       // slots are in bone order here: find the dominant one
  for (int i = 1; i < 4; i++) if (a_weights[i] > a_weights[dom]) dom = i;
  vec3 P = skin(a_rest, a_bones, a_weights, a_center, dom);
  if (u_fixDomain == 2) P += texelFetch(u_fix, ivec2(gl_VertexID % u_fixW, gl_VertexID / u_fixW), 0).xyz;
  v_pos = P;
  v_uv = a_uv;
  v_color = a_color;
  gl_Position = u_mvp * vec4(P, 1.0);
}
`;

// Flat shading (the face normal from dFdx / dFdy of the position, lit from the eye). Without a
// surface (u_surface 0) a fixed grey-blue; with one, the glTF base colour: the material's factor
// times the vertex colour times the base colour texture at the UV (sampled as stored, glTF's UV
// origin top left as the image's first row: uploaded without a flip), times 0.3 + 0.7 d.
export const FRAGMENT_SHADER = `#version 300 es
precision highp float;
in vec3 v_pos;
in vec2 v_uv;
in vec4 v_color;
uniform int u_wire;
uniform vec3 u_light;
uniform int u_surface;        // 0 plain shading, 1 base colour
uniform int u_textured;       // 1: the base colour texture is bound to u_base
uniform vec4 u_baseColor;     // baseColorFactor
uniform sampler2D u_base;
out vec4 color;
void main() {
  if (u_wire == 1) { color = vec4(0.08, 0.1, 0.14, 1.0); return; }
  vec3 n = normalize(cross(dFdx(v_pos), dFdy(v_pos)));
  float d = abs(dot(n, u_light));
  if (u_surface == 0) {
    color = vec4(vec3(0.25, 0.27, 0.3) + d * vec3(0.62, 0.55, 0.45), 1.0);
    return;
  }
  vec4 base = u_baseColor * v_color;
  if (u_textured == 1) base *= texture(u_base, v_uv);
  color = vec4(base.rgb * (0.3 + 0.7 * d), 1.0);
}
`;

// Scatter of one frame's correction set into the correction texture: one point per corrected id.
export const FIX_VERTEX_SHADER = `#version 300 es
precision highp float;
in int a_id;
in vec3 a_value;
uniform int u_w;
uniform ivec2 u_size;
out vec3 v_value;
void main() {
  vec2 p = (vec2(float(a_id % u_w), float(a_id / u_w)) + 0.5) / vec2(u_size);
  gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
  gl_PointSize = 1.0;
  v_value = a_value;
}
`;

export const FIX_FRAGMENT_SHADER = `#version 300 es
precision highp float;
in vec3 v_value;
out vec4 color;
void main() { color = vec4(v_value, 0.0); }
`;

// Reference drawing (tests): positions computed elsewhere (the Python decoder), same camera and
// shading, so that a screenshot of the GPU decode can be compared with one of the CPU decode.
export const REF_VERTEX_SHADER = `#version 300 es
precision highp float;
in vec3 a_pos;
in vec2 a_uv;
in vec4 a_color;
uniform mat4 u_mvp;
out vec3 v_pos;
out vec2 v_uv;
out vec4 v_color;
void main() { v_pos = a_pos; v_uv = a_uv; v_color = a_color; gl_Position = u_mvp * vec4(a_pos, 1.0); }
`;
