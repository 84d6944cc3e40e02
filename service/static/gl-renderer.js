// WebGL 2 mesh renderer: every triangle of the mesh in one draw call, with no vertex buffers.
//
// The mesh lives in textures: node coordinates (RGBA32F: the float32 value of x and y and
// what float32 lost of them), the three nodes of each triangle (RGBA32UI) and the colour bin
// of each cell (R8UI). The vertex shader finds its triangle and corner from gl_VertexID, so
// a 10^6-triangle mesh takes ~30 MB of GPU memory and changing the colouring uploads 1 MB.
// Coordinates are taken relative to the view centre in two float32 parts, so deep zooms onto
// a trailing edge do not jitter. Edges are drawn in the same pass from barycentric
// coordinates, and fade out where cells get too small on screen to show them.
//
// Each full drawing is copied into a texture; while the view moves, `quick` shows that copy
// moved and scaled (one quad), so a slow GPU (or a software one) keeps up with the gesture
// and the full drawing follows when the view rests. `lastCost` is how long the GPU took for
// the last full drawing (measured with a fence, without blocking).

const VERTEX_SHADER = `#version 300 es
precision highp float;
precision highp int;
precision highp usampler2D;
uniform highp usampler2D uTriangles;
uniform highp sampler2D uPoints;
uniform highp usampler2D uBins;
uniform int uWidth;
uniform vec2 uCentreHi;
uniform vec2 uCentreLo;
uniform vec2 uScale;      // clip units per world unit
uniform vec2 uPixels;     // drawing buffer size in pixels
uniform vec3 uColours[9];
flat out vec3 vColour;
flat out float vEdge;
out vec3 vBary;

ivec2 texel(int i) { return ivec2(i % uWidth, i / uWidth); }

vec2 node(uint index) {
  vec4 p = texelFetch(uPoints, texel(int(index)), 0);
  return (p.xy - uCentreHi) + (p.zw - uCentreLo);
}

void main() {
  int cell = gl_VertexID / 3;
  int corner = gl_VertexID - 3 * cell;
  uvec4 nodes = texelFetch(uTriangles, texel(cell), 0);
  vec2 a = node(nodes.x) * uScale;
  vec2 b = node(nodes.y) * uScale;
  vec2 c = node(nodes.z) * uScale;
  vec2 here = corner == 0 ? a : (corner == 1 ? b : c);
  gl_Position = vec4(here, 0.0, 1.0);
  vBary = vec3(corner == 0 ? 1.0 : 0.0, corner == 1 ? 1.0 : 0.0, corner == 2 ? 1.0 : 0.0);
  vColour = uColours[texelFetch(uBins, texel(cell), 0).r];
  // Height of the cell on screen (pixels) decides whether its edges can be seen.
  vec2 half_pixels = 0.5 * uPixels;
  vec2 ab = (b - a) * half_pixels, bc = (c - b) * half_pixels, ca = (a - c) * half_pixels;
  float twice_area = abs(ab.x * bc.y - ab.y * bc.x);
  float longest = max(max(length(ab), length(bc)), length(ca));
  vEdge = smoothstep(3.0, 9.0, twice_area / max(longest, 1e-6));
}`;

const FRAGMENT_SHADER = `#version 300 es
precision highp float;
flat in vec3 vColour;
flat in float vEdge;
in vec3 vBary;
uniform float uEdges;
out vec4 outColour;
void main() {
  vec3 width = fwidth(vBary);
  vec3 inside = smoothstep(vec3(0.0), 1.2 * width, vBary);
  float edge = (1.0 - min(min(inside.x, inside.y), inside.z)) * vEdge * uEdges;
  outColour = vec4(mix(vColour, vec3(0.15), 0.45 * edge), 1.0);
}`;

const SNAPSHOT_VERTEX_SHADER = `#version 300 es
uniform vec4 uRect; // where the snapshot lands, in clip space: x0, y0, x1, y1
out vec2 vUv;
void main() {
  vec2 corner = vec2(float(gl_VertexID & 1), float(gl_VertexID >> 1));
  vUv = corner;
  gl_Position = vec4(mix(uRect.xy, uRect.zw, corner), 0.0, 1.0);
}`;

const SNAPSHOT_FRAGMENT_SHADER = `#version 300 es
precision mediump float;
uniform sampler2D uSnapshot;
in vec2 vUv;
out vec4 outColour;
void main() { outColour = vec4(texture(uSnapshot, vUv).rgb, 1.0); }`;

function compile(gl, type, source) {
  const shader = gl.createShader(type);
  gl.shaderSource(shader, source);
  gl.compileShader(shader);
  if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) {
    throw new Error(`shader: ${gl.getShaderInfoLog(shader)}`);
  }
  return shader;
}

function link(gl, vertexSource, fragmentSource) {
  const program = gl.createProgram();
  gl.attachShader(program, compile(gl, gl.VERTEX_SHADER, vertexSource));
  gl.attachShader(program, compile(gl, gl.FRAGMENT_SHADER, fragmentSource));
  gl.linkProgram(program);
  if (!gl.getProgramParameter(program, gl.LINK_STATUS)) {
    throw new Error(`program: ${gl.getProgramInfoLog(program)}`);
  }
  return program;
}

export class GlRenderer {
  /** A renderer for the canvas, or null when WebGL 2 is not available. */
  static create(canvas) {
    const gl = canvas.getContext("webgl2", { antialias: true, alpha: false, depth: false,
      stencil: false, preserveDrawingBuffer: false });
    if (!gl) return null;
    try {
      return new GlRenderer(gl);
    } catch (error) {
      console.warn("WebGL 2 renderer unavailable:", error.message);
      return null;
    }
  }

  constructor(gl) {
    this.kind = "webgl2";
    this.gl = gl;
    this.program = link(gl, VERTEX_SHADER, FRAGMENT_SHADER);
    this.uniforms = {};
    for (const name of ["uTriangles", "uPoints", "uBins", "uWidth", "uCentreHi", "uCentreLo",
      "uScale", "uPixels", "uColours", "uEdges"]) {
      this.uniforms[name] = gl.getUniformLocation(this.program, name);
    }
    this.snapshotProgram = link(gl, SNAPSHOT_VERTEX_SHADER, SNAPSHOT_FRAGMENT_SHADER);
    this.snapshotRect = gl.getUniformLocation(this.snapshotProgram, "uRect");
    this.snapshotSampler = gl.getUniformLocation(this.snapshotProgram, "uSnapshot");
    this.snapshot = gl.createTexture();
    this.snapshotView = null;
    this.vao = gl.createVertexArray();
    this.width = Math.min(4096, gl.getParameter(gl.MAX_TEXTURE_SIZE));
    this.cells = 0;
    this.textures = {};
    this.lastCost = 0;
  }

  texture(unit, name, internalFormat, format, type, data, count, perTexel) {
    const gl = this.gl;
    const rows = Math.max(1, Math.ceil(count / this.width));
    const padded = new data.constructor(rows * this.width * perTexel);
    padded.set(data);
    if (this.textures[name]) gl.deleteTexture(this.textures[name]);
    const texture = gl.createTexture();
    gl.activeTexture(gl.TEXTURE0 + unit);
    gl.bindTexture(gl.TEXTURE_2D, texture);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    gl.texImage2D(gl.TEXTURE_2D, 0, internalFormat, this.width, rows, 0, format, type, padded);
    for (const parameter of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) {
      gl.texParameteri(gl.TEXTURE_2D, parameter, gl.NEAREST);
    }
    this.textures[name] = texture;
  }

  /** Upload a mesh: points (Float64Array x, y, ...) and triangles (Uint32Array). */
  setMesh(points, triangles) {
    const gl = this.gl;
    const n = points.length / 2;
    const split = new Float32Array(4 * n);
    for (let i = 0; i < n; i++) {
      const x = points[2 * i], y = points[2 * i + 1];
      const hx = Math.fround(x), hy = Math.fround(y);
      split[4 * i] = hx;
      split[4 * i + 1] = hy;
      split[4 * i + 2] = x - hx;
      split[4 * i + 3] = y - hy;
    }
    this.texture(1, "points", gl.RGBA32F, gl.RGBA, gl.FLOAT, split, n, 4);
    const m = triangles.length / 3;
    const nodes = new Uint32Array(4 * m);
    for (let t = 0; t < m; t++) {
      nodes[4 * t] = triangles[3 * t];
      nodes[4 * t + 1] = triangles[3 * t + 1];
      nodes[4 * t + 2] = triangles[3 * t + 2];
    }
    this.texture(0, "triangles", gl.RGBA32UI, gl.RGBA_INTEGER, gl.UNSIGNED_INT, nodes, m, 4);
    this.cells = m;
  }

  /** Colour bin of each cell (Uint8Array) and the colour of each bin ([[r, g, b], ...]). */
  setBins(bins, colours) {
    const gl = this.gl;
    this.texture(2, "bins", gl.R8UI, gl.RED_INTEGER, gl.UNSIGNED_BYTE, bins, bins.length, 1);
    this.colours = new Float32Array(colours.flat());
  }

  clear() {
    this.cells = 0;
    this.snapshotView = null;
  }

  /** Whether `quick` can stand in for a full drawing of `view`. */
  canQuick(view) {
    const from = this.snapshotView;
    return Boolean(from && from.width === view.width && from.height === view.height && from.dpr === view.dpr);
  }

  /** The last full drawing, moved and scaled to `view`. */
  quick(view) {
    const gl = this.gl;
    const from = this.snapshotView;
    gl.viewport(0, 0, gl.drawingBufferWidth, gl.drawingBufferHeight);
    gl.clearColor(1, 1, 1, 1);
    gl.clear(gl.COLOR_BUFFER_BIT);
    // The snapshot's corners in world units, then in clip space of the new view.
    const halfWidth = from.width / 2 / from.scale, halfHeight = from.height / 2 / from.scale;
    const clipX = (x) => ((x - view.cx) * view.scale * 2) / view.width;
    const clipY = (y) => ((y - view.cy) * view.scale * 2) / view.height;
    gl.useProgram(this.snapshotProgram);
    gl.bindVertexArray(this.vao);
    gl.activeTexture(gl.TEXTURE3);
    gl.bindTexture(gl.TEXTURE_2D, this.snapshot);
    gl.uniform1i(this.snapshotSampler, 3);
    gl.uniform4f(this.snapshotRect, clipX(from.cx - halfWidth), clipY(from.cy - halfHeight),
      clipX(from.cx + halfWidth), clipY(from.cy + halfHeight));
    gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
  }

  /** Copy what was just drawn (before the browser shows and discards it) for `quick`. */
  keepSnapshot(view) {
    const gl = this.gl;
    gl.activeTexture(gl.TEXTURE3);
    gl.bindTexture(gl.TEXTURE_2D, this.snapshot);
    gl.copyTexImage2D(gl.TEXTURE_2D, 0, gl.RGB, 0, 0, gl.drawingBufferWidth, gl.drawingBufferHeight, 0);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
    this.snapshotView = { ...view };
  }

  /** Measure how long the GPU takes for what was just sent, without waiting for it. */
  timeGpu() {
    const gl = this.gl;
    const sync = gl.fenceSync(gl.SYNC_GPU_COMMANDS_COMPLETE, 0);
    if (!sync) return;
    gl.flush();
    const start = performance.now();
    const check = () => {
      if (gl.getSyncParameter(sync, gl.SYNC_STATUS) === gl.SIGNALED) {
        this.lastCost = performance.now() - start;
        gl.deleteSync(sync);
      } else {
        setTimeout(check, 4);
      }
    };
    setTimeout(check, 0);
  }

  /**
   * Draw with the view {cx, cy, scale (CSS px per world unit), width, height (CSS px), dpr}.
   * `edges` (0 to 1) fades the cell edges.
   */
  draw(view, { edges = 1 } = {}) {
    const gl = this.gl;
    const pixels = [gl.drawingBufferWidth, gl.drawingBufferHeight];
    gl.viewport(0, 0, pixels[0], pixels[1]);
    gl.clearColor(1, 1, 1, 1);
    gl.clear(gl.COLOR_BUFFER_BIT);
    if (!this.cells || !this.textures.bins) return;
    gl.useProgram(this.program);
    gl.bindVertexArray(this.vao);
    for (const [unit, name] of [[0, "triangles"], [1, "points"], [2, "bins"]]) {
      gl.activeTexture(gl.TEXTURE0 + unit);
      gl.bindTexture(gl.TEXTURE_2D, this.textures[name]);
    }
    const u = this.uniforms;
    gl.uniform1i(u.uTriangles, 0);
    gl.uniform1i(u.uPoints, 1);
    gl.uniform1i(u.uBins, 2);
    gl.uniform1i(u.uWidth, this.width);
    const hx = Math.fround(view.cx), hy = Math.fround(view.cy);
    gl.uniform2f(u.uCentreHi, hx, hy);
    gl.uniform2f(u.uCentreLo, view.cx - hx, view.cy - hy);
    gl.uniform2f(u.uScale, (2 * view.scale) / view.width, (2 * view.scale) / view.height);
    gl.uniform2f(u.uPixels, pixels[0], pixels[1]);
    gl.uniform3fv(u.uColours, this.colours);
    gl.uniform1f(u.uEdges, edges);
    gl.drawArrays(gl.TRIANGLES, 0, 3 * this.cells);
    this.keepSnapshot(view);
    this.timeGpu();
  }
}
