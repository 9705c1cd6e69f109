// WebGL2 side of the player: what a rest domain's geometry (geometry.js: GimGeometry,
// VertexGeometry) holds uploaded once, per frame only the pose row, the DT frame and the correction
// set; one draw call (triangles or wireframe lines); transform feedback reads the vertex shader's
// positions back.

import { surfaceArrays } from './geometry.js';
import { FIX_FRAGMENT_SHADER, FIX_VERTEX_SHADER, FRAGMENT_SHADER, REF_VERTEX_SHADER } from './shaders.js';

const METHODS = { lbs: 0, dqs: 1, orcs: 2 };

function compile(gl, type, src) {
  const s = gl.createShader(type);
  gl.shaderSource(s, src);
  gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(`shader: ${gl.getShaderInfoLog(s)}`);
  return s;
}

function program(gl, vs, fs, varyings) {
  const p = gl.createProgram();
  gl.attachShader(p, compile(gl, gl.VERTEX_SHADER, vs));
  gl.attachShader(p, compile(gl, gl.FRAGMENT_SHADER, fs));
  if (varyings) gl.transformFeedbackVaryings(p, varyings, gl.SEPARATE_ATTRIBS);
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(`program: ${gl.getProgramInfoLog(p)}`);
  return p;
}

function texture(gl, internal, format, type, w, h, data) {
  const t = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_2D, t);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
  gl.texImage2D(gl.TEXTURE_2D, 0, internal, w, h, 0, format, type, data);
  return t;
}

/**
 * The base colour texture of a surface (surface.js): an ImageBitmap as stored (glTF's UV origin is
 * the image's top left, WebGL's first row: no flip), with the glTF sampler's filters and wraps.
 */
export function imageTexture(gl, image, sampler) {
  const t = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_2D, t);
  gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);
  gl.pixelStorei(gl.UNPACK_PREMULTIPLY_ALPHA_WEBGL, false);
  gl.pixelStorei(gl.UNPACK_COLORSPACE_CONVERSION_WEBGL, gl.NONE);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA8, gl.RGBA, gl.UNSIGNED_BYTE, image);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, sampler.min);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, sampler.mag);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, sampler.wrapS);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, sampler.wrapT);
  if (sampler.mipmaps) gl.generateMipmap(gl.TEXTURE_2D);
  return t;
}

/** Unique undirected edges of a triangle list, for the wireframe. */
function edges(F) {
  const seen = new Set();
  const out = [];
  for (let i = 0; i < F.length; i += 3) {
    for (let e = 0; e < 3; e++) {
      const a = F[i + e], b = F[i + ((e + 1) % 3)];
      const key = a < b ? a * 4294967296 + b : b * 4294967296 + a;
      if (!seen.has(key)) { seen.add(key); out.push(a, b); }
    }
  }
  return Uint32Array.from(out);
}

export class Renderer {
  constructor(canvas, antialias = true) {
    const gl = canvas.getContext('webgl2', { antialias, preserveDrawingBuffer: false });
    if (!gl) throw new Error('this browser has no WebGL2: the player needs it');
    this.gl = gl;
    this.canvas = canvas;
    if (!gl.getExtension('EXT_color_buffer_float')) throw new Error('WebGL2 without EXT_color_buffer_float: corrections cannot be applied on the GPU');
    this.fixProg = program(gl, FIX_VERTEX_SHADER, FIX_FRAGMENT_SHADER);
    this.programs = new Map(); // vertex shader source -> {prog, loc}
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    this.wire = false;
  }

  /** The drawing program of a rest domain's vertex shader (compiled once) and its uniforms. */
  use(vertexShader) {
    const gl = this.gl;
    if (!this.programs.has(vertexShader)) {
      const prog = program(gl, vertexShader, FRAGMENT_SHADER, ['v_pos']);
      const loc = {};
      const n = gl.getProgramParameter(prog, gl.ACTIVE_UNIFORMS);
      for (let i = 0; i < n; i++) {
        const name = gl.getActiveUniform(prog, i).name;
        loc[name] = gl.getUniformLocation(prog, name);
      }
      // uniforms a program does not use are null locations (a no-op to set)
      this.programs.set(vertexShader, { prog, loc: new Proxy(loc, { get: (o, k) => o[k] ?? null }) });
    }
    ({ prog: this.prog, loc: this.loc } = this.programs.get(vertexShader));
  }

  /**
   * Upload what never changes. `geometry` a GimGeometry or VertexGeometry (geometry.js); `anim`
   * {method, bones, video {pw, ph, maxValue} or null, fix {domain} or null}; `surface` from
   * surface.readSurface (UVs, colours, base colour factor and texture) or null.
   */
  setup(geometry, anim, surface = null) {
    const gl = this.gl;
    this.use(geometry.vertexShader);
    this.geometry = geometry;
    this.anim = anim;
    this.surface = surface;
    this.nOut = geometry.n;
    this.uploadTextures(geometry, anim, surface);
    this.setupFixTarget(geometry, anim);
    this.setupMesh(geometry.arrays(), geometry.faces);
    this.setupFixPoints();
    this.setupFeedback();
    // static uniforms
    gl.useProgram(this.prog);
    const L = this.loc;
    geometry.uniforms(gl, L);
    gl.uniform1i(L.u_method, METHODS[anim.method]);
    gl.uniform1i(L.u_useDT, anim.video ? 1 : 0);
    gl.uniform1i(L.u_dtPH, anim.video ? anim.video.ph : 0);
    gl.uniform1f(L.u_dtMax, anim.video ? anim.video.maxValue : 1);
    gl.uniform1i(L.u_fixDomain, anim.fix ? (anim.fix.domain === 'texel' ? 1 : 2) : 0);
    gl.uniform1i(L.u_fixW, this.fixW);
    gl.uniform1i(L.u_surface, surface ? 1 : 0);
    gl.uniform1i(L.u_textured, surface && surface.image ? 1 : 0);
    gl.uniform4fv(L.u_baseColor, surface ? surface.factor : [1, 1, 1, 1]);
    this.units = geometry.units;
    this.units.forEach((name, i) => gl.uniform1i(L[`u_${name}`], i));
  }

  /** The geometry's rest textures, the pose row, the DT frame and the base colour texture. */
  uploadTextures(geometry, anim, surface) {
    const gl = this.gl;
    this.tex = Object.fromEntries(Object.entries(geometry.textures(gl)).map(([k, a]) => [k, texture(gl, ...a)]));
    Object.assign(this.tex, {
      pose: texture(gl, gl.RGBA32F, gl.RGBA, gl.FLOAT, 4 * anim.bones, 1, null),
      dt: anim.video
        ? texture(gl, gl.R16UI, gl.RED_INTEGER, gl.UNSIGNED_SHORT, anim.video.pw, 3 * anim.video.ph, null)
        : texture(gl, gl.R16UI, gl.RED_INTEGER, gl.UNSIGNED_SHORT, 1, 1, new Uint16Array(1)),
      base: surface && surface.image
        ? imageTexture(gl, surface.image, surface.sampler)
        : texture(gl, gl.RGBA8, gl.RGBA, gl.UNSIGNED_BYTE, 1, 1, new Uint8Array([255, 255, 255, 255])),
    });
  }

  /** The correction target: the geometry's fixTarget for the file's correction domain (1 x 1 without). */
  setupFixTarget(geometry, anim) {
    const gl = this.gl;
    [this.fixW, this.fixH] = anim.fix ? geometry.fixTarget(anim.fix.domain) : [1, 1];
    this.tex.fix = texture(gl, gl.RGBA32F, gl.RGBA, gl.FLOAT, this.fixW, this.fixH, null);
    this.fixFB = gl.createFramebuffer();
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.fixFB);
    gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, this.tex.fix, 0);
    if (gl.checkFramebufferStatus(gl.FRAMEBUFFER) !== gl.FRAMEBUFFER_COMPLETE) throw new Error('float correction target unsupported');
    gl.clearColor(0, 0, 0, 0);
    gl.clear(gl.COLOR_BUFFER_BIT);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
  }

  /** Vertex arrays [name, data, size, isInt] and faces: the triangle and the wireframe VAOs. */
  setupMesh(arrays, faces) {
    const gl = this.gl;
    const buffers = arrays.map(([name, data, size, isInt]) => {
      const b = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, b);
      gl.bufferData(gl.ARRAY_BUFFER, data, gl.STATIC_DRAW);
      return { loc: gl.getAttribLocation(this.prog, name), b, size, isInt };
    });
    const bindArrays = () => {
      for (const { loc, b, size, isInt } of buffers) {
        if (loc < 0) continue;
        gl.bindBuffer(gl.ARRAY_BUFFER, b);
        gl.enableVertexAttribArray(loc);
        if (isInt) gl.vertexAttribIPointer(loc, size, gl.INT, 0, 0);
        else gl.vertexAttribPointer(loc, size, gl.FLOAT, false, 0, 0);
      }
    };
    this.vao = gl.createVertexArray();
    gl.bindVertexArray(this.vao);
    bindArrays();
    this.triBuf = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, this.triBuf);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, faces, gl.STATIC_DRAW);
    this.nTri = faces.length;
    gl.bindVertexArray(null);
    this.lineVao = gl.createVertexArray();
    gl.bindVertexArray(this.lineVao);
    bindArrays();
    const E = edges(faces);
    const eb = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, eb);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, E, gl.STATIC_DRAW);
    this.nLines = E.length;
    gl.bindVertexArray(null);
  }

  /** The point buffers of one frame's corrections (ids and values), grown on demand. */
  setupFixPoints() {
    const gl = this.gl;
    this.fixVao = gl.createVertexArray();
    gl.bindVertexArray(this.fixVao);
    const cap = 1024;
    this.fixCap = cap;
    this.fixIdBuf = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, this.fixIdBuf);
    gl.bufferData(gl.ARRAY_BUFFER, cap * 4, gl.DYNAMIC_DRAW);
    let loc = gl.getAttribLocation(this.fixProg, 'a_id');
    gl.enableVertexAttribArray(loc);
    gl.vertexAttribIPointer(loc, 1, gl.INT, 0, 0);
    this.fixValBuf = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, this.fixValBuf);
    gl.bufferData(gl.ARRAY_BUFFER, cap * 12, gl.DYNAMIC_DRAW);
    loc = gl.getAttribLocation(this.fixProg, 'a_value');
    gl.enableVertexAttribArray(loc);
    gl.vertexAttribPointer(loc, 3, gl.FLOAT, false, 0, 0);
    gl.bindVertexArray(null);
    this.fixCount = 0;
  }

  /** The transform feedback target: the positions of the nOut output vertices. */
  setupFeedback() {
    const gl = this.gl;
    this.tfBuf = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, this.tfBuf);
    gl.bufferData(gl.ARRAY_BUFFER, this.nOut * 12, gl.STREAM_READ);
    gl.bindBuffer(gl.ARRAY_BUFFER, null);
    this.tf = gl.createTransformFeedback();
    gl.bindTransformFeedback(gl.TRANSFORM_FEEDBACK, this.tf);
    gl.bindBufferBase(gl.TRANSFORM_FEEDBACK_BUFFER, 0, this.tfBuf);
    gl.bindTransformFeedback(gl.TRANSFORM_FEEDBACK, null);
    gl.bindBuffer(gl.ARRAY_BUFFER, null);
  }

  /** Per-frame upload: the pose row (4 texels per bone), the DT frame, the correction set. */
  uploadFrame(pose, dtFrame, scale, fix) {
    const gl = this.gl;
    gl.bindTexture(gl.TEXTURE_2D, this.tex.pose);
    gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, 4 * this.anim.bones, 1, gl.RGBA, gl.FLOAT, pose);
    if (dtFrame) {
      gl.bindTexture(gl.TEXTURE_2D, this.tex.dt);
      gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, this.anim.video.pw, 3 * this.anim.video.ph, gl.RED_INTEGER, gl.UNSIGNED_SHORT, dtFrame);
    }
    gl.useProgram(this.prog);
    gl.uniform3fv(this.loc.u_dtScale, scale);
    if (this.anim.fix) {
      gl.bindFramebuffer(gl.FRAMEBUFFER, this.fixFB);
      gl.viewport(0, 0, this.fixW, this.fixH);
      gl.disable(gl.DEPTH_TEST);
      gl.clearColor(0, 0, 0, 0);
      gl.clear(gl.COLOR_BUFFER_BIT);
      if (fix.ids.length > this.fixCap) { // grow the point buffers
        this.fixCap = 2 * fix.ids.length;
        gl.bindBuffer(gl.ARRAY_BUFFER, this.fixIdBuf);
        gl.bufferData(gl.ARRAY_BUFFER, this.fixCap * 4, gl.DYNAMIC_DRAW);
        gl.bindBuffer(gl.ARRAY_BUFFER, this.fixValBuf);
        gl.bufferData(gl.ARRAY_BUFFER, this.fixCap * 12, gl.DYNAMIC_DRAW);
      }
      if (fix.ids.length) {
        gl.bindBuffer(gl.ARRAY_BUFFER, this.fixIdBuf);
        gl.bufferSubData(gl.ARRAY_BUFFER, 0, fix.ids);
        gl.bindBuffer(gl.ARRAY_BUFFER, this.fixValBuf);
        gl.bufferSubData(gl.ARRAY_BUFFER, 0, fix.values);
        gl.useProgram(this.fixProg);
        gl.uniform1i(gl.getUniformLocation(this.fixProg, 'u_w'), this.fixW);
        gl.uniform2i(gl.getUniformLocation(this.fixProg, 'u_size'), this.fixW, this.fixH);
        gl.bindVertexArray(this.fixVao);
        gl.drawArrays(gl.POINTS, 0, fix.ids.length);
        gl.bindVertexArray(null);
      }
      gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    }
  }

  bindAll() {
    const gl = this.gl;
    gl.useProgram(this.prog);
    this.units.forEach((name, i) => {
      gl.activeTexture(gl.TEXTURE0 + i);
      gl.bindTexture(gl.TEXTURE_2D, this.tex[name]);
    });
    gl.activeTexture(gl.TEXTURE0);
  }

  draw(mvp, light) {
    const gl = this.gl;
    const c = this.canvas;
    gl.viewport(0, 0, c.width, c.height);
    gl.clearColor(0.93, 0.94, 0.96, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    this.bindAll();
    gl.uniformMatrix4fv(this.loc.u_mvp, false, mvp);
    gl.uniform3fv(this.loc.u_light, light);
    gl.uniform1i(this.loc.u_wire, this.wire ? 1 : 0);
    if (this.wire) {
      gl.bindVertexArray(this.lineVao);
      gl.drawElements(gl.LINES, this.nLines, gl.UNSIGNED_INT, 0);
    } else {
      gl.bindVertexArray(this.vao);
      gl.drawElements(gl.TRIANGLES, this.nTri, gl.UNSIGNED_INT, 0);
    }
    gl.bindVertexArray(null);
  }

  /**
   * Draw given positions (Float32Array 3 n, output vertex order) with the same faces and shading.
   * `ref` (or null: the plain shading) draws a surface given elsewhere too: {uv: Float32Array (2 n),
   * colors: Float32Array (4 n) or null, factor [r, g, b, a], image: ImageBitmap or null, sampler,
   * faces: Uint32Array (3 m) or null (the decoded faces)}.
   */
  drawReference(positions, mvp, light, ref = null) {
    const gl = this.gl;
    if (!this.refProg) {
      this.refProg = program(gl, REF_VERTEX_SHADER, FRAGMENT_SHADER);
      this.refVao = gl.createVertexArray();
      gl.bindVertexArray(this.refVao);
      this.refBufs = {};
      for (const [name, size] of [['a_pos', 3], ['a_uv', 2], ['a_color', 4]]) {
        const b = this.refBufs[name] = gl.createBuffer();
        gl.bindBuffer(gl.ARRAY_BUFFER, b);
        const loc = gl.getAttribLocation(this.refProg, name);
        if (loc < 0) continue;
        gl.enableVertexAttribArray(loc);
        gl.vertexAttribPointer(loc, size, gl.FLOAT, false, 0, 0);
      }
      gl.bindVertexArray(null);
    }
    const n = positions.length / 3;
    const arrays = { a_pos: positions, ...Object.fromEntries(surfaceArrays(ref || {}, n).map((a) => [a[0], a[1]])) };
    for (const [name, data] of Object.entries(arrays)) {
      gl.bindBuffer(gl.ARRAY_BUFFER, this.refBufs[name]);
      gl.bufferData(gl.ARRAY_BUFFER, data, gl.STREAM_DRAW);
    }
    gl.bindBuffer(gl.ARRAY_BUFFER, null);
    let tex = null, faces = null;
    if (ref && ref.image) tex = imageTexture(gl, ref.image, ref.sampler);
    gl.bindVertexArray(this.refVao);
    if (ref && ref.faces) {
      faces = gl.createBuffer();
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, faces);
      gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, ref.faces, gl.STREAM_DRAW);
    } else {
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, this.triBuf); // the faces of the file shown now
    }
    const c = this.canvas;
    gl.viewport(0, 0, c.width, c.height);
    gl.clearColor(0.93, 0.94, 0.96, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    gl.useProgram(this.refProg);
    const u = (name) => gl.getUniformLocation(this.refProg, name);
    gl.uniformMatrix4fv(u('u_mvp'), false, mvp);
    gl.uniform3fv(u('u_light'), light);
    gl.uniform1i(u('u_wire'), 0);
    gl.uniform1i(u('u_surface'), ref ? 1 : 0);
    gl.uniform1i(u('u_textured'), tex ? 1 : 0);
    gl.uniform4fv(u('u_baseColor'), ref && ref.factor ? ref.factor : [1, 1, 1, 1]);
    gl.uniform1i(u('u_base'), 0);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, tex);
    gl.drawElements(gl.TRIANGLES, faces ? ref.faces.length : this.nTri, gl.UNSIGNED_INT, 0);
    gl.bindVertexArray(null);
    if (faces) gl.deleteBuffer(faces);
    gl.bindTexture(gl.TEXTURE_2D, null);
    if (tex) gl.deleteTexture(tex);
  }

  /** Positions the vertex shader computes for the uploaded frame: Float32Array (3 n). */
  readback() {
    const gl = this.gl;
    this.bindAll();
    gl.enable(gl.RASTERIZER_DISCARD);
    gl.bindVertexArray(this.vao);
    gl.bindTransformFeedback(gl.TRANSFORM_FEEDBACK, this.tf);
    gl.beginTransformFeedback(gl.POINTS);
    gl.drawArrays(gl.POINTS, 0, this.nOut);
    gl.endTransformFeedback();
    gl.bindTransformFeedback(gl.TRANSFORM_FEEDBACK, null);
    gl.bindVertexArray(null);
    gl.disable(gl.RASTERIZER_DISCARD);
    const out = new Float32Array(3 * this.nOut);
    gl.bindBuffer(gl.COPY_READ_BUFFER, this.tfBuf);
    gl.getBufferSubData(gl.COPY_READ_BUFFER, 0, out);
    gl.bindBuffer(gl.COPY_READ_BUFFER, null);
    return out;
  }
}
