// What the renderer uploads once for each rest domain (codec/decoder.js GimRest / VertexRest): its
// vertex shader, its textures and vertex attributes, its static uniforms and its correction
// target. Renderer.setup is the same for both; only these two types differ.

import { GIM_VERTEX_SHADER, VERTICES_VERTEX_SHADER } from './shaders.js';

/** (a_uv, a_color) arrays of n vertices for a surface: zeros without UVs, ones without colours. */
export function surfaceArrays(surface, n) {
  return [['a_uv', surface.uv || new Float32Array(2 * n), 2, false],
    ['a_color', surface.colors || new Float32Array(4 * n).fill(1), 4, false]];
}

/** Correction target of n output vertices (vertex domain): fixW x ceil(n / fixW) texels. */
function vertexTarget(n) {
  const w = Math.min(4096, n);
  return [w, Math.ceil(n / w)];
}

/**
 * Rest domain "gim": W x H RGBA16UI textures (MCGIM, ISM, WSM, CoR), per output vertex three texel
 * ids and coefficients (a_texel, a_bary), corrections on the texels (W x H) or the output vertices.
 */
export class GimGeometry {
  constructor(rest) {
    this.rest = rest;
    this.domain = 'gim';
    this.vertexShader = GIM_VERTEX_SHADER;
    this.units = ['mcgim', 'ism', 'wsm', 'cor', 'dt', 'pose', 'fix', 'base'];
    this.n = rest.mesh.n;
    this.faces = rest.mesh.faces;
  }

  /** name -> [internal format, format, type, width, height, data] of the rest textures. */
  textures(gl) {
    const r = this.rest;
    const u16 = (data) => [gl.RGBA16UI, gl.RGBA_INTEGER, gl.UNSIGNED_SHORT, r.W, r.H, data];
    return { mcgim: u16(r.Q), ism: u16(r.ism), wsm: u16(r.wsm), cor: u16(r.cor || new Uint16Array(r.W * r.H * 4)) };
  }

  arrays() {
    return [['a_texel', this.rest.mesh.texels, 3, true], ['a_bary', this.rest.mesh.bary, 3, false]];
  }

  uniforms(gl, L) {
    const r = this.rest;
    gl.uniform1i(L.u_W, r.W);
    gl.uniform1i(L.u_mapBits, r.mapBits);
    gl.uniform1i(L.u_original, r.mesh.original ? 1 : 0);
    gl.uniform3fv(L.u_offset, r.offset);
    gl.uniform3fv(L.u_size, r.size);
  }

  fixTarget(domain) {
    return domain === 'texel' ? [this.rest.W, this.rest.H] : vertexTarget(this.n);
  }

  /** A segment's corrections as the GPU scatters them: texel ids (lin order) -> image texels. */
  gpuFixes(fixes, domain) {
    if (!fixes || domain !== 'texel') return fixes;
    const lin = this.rest.lin;
    return fixes.map((f) => ({ ids: f.ids.map((i) => lin[i]), values: f.values }));
  }
}

/**
 * Rest domain "vertices": no textures of its own; per input vertex its rest position, bones,
 * weights (and ORCS center) as attributes, and the surface's UVs and colours; corrections on the
 * output vertices.
 */
export class VertexGeometry {
  constructor(rest, surface = null) {
    this.rest = rest;
    this.surface = surface;
    this.domain = 'vertices';
    this.vertexShader = VERTICES_VERTEX_SHADER;
    this.units = ['pose', 'fix', 'base'];
    this.n = rest.n;
    this.faces = rest.faces;
  }

  textures() {
    return {};
  }

  arrays() {
    const r = this.rest;
    return [['a_rest', r.rest, 3, false], ['a_bones', r.bones, 4, true], ['a_weights', r.weights, 4, false]]
      .concat(r.centers ? [['a_center', r.centers, 3, false]] : [])
      .concat(this.surface ? surfaceArrays(this.surface, r.n) : []);
  }

  uniforms() {}

  fixTarget() {
    return vertexTarget(this.n);
  }

  gpuFixes(fixes) {
    return fixes;
  }
}
