// jaxlm viewer: a small WebGL2 renderer of a jaxlm lightmap (docs/export.md).
//
// It reads level.glb (jaxlm export's glTF with the JAXLM_lightmap extension), uploads the
// BC6H/BC7 blocks unchanged through EXT_texture_compression_bptc (decoded half floats from
// fallback.bin where the extension is missing) and samples them with the shipped GLSL of
// jaxlm/runtime/lightmap.glsl, inlined into this page as #jaxlm-lightmap-glsl. Camera, tone
// map and sRGB encoding are those of jaxlm.rendering, so a view at the default camera draws
// what `jaxlm render --filter bilinear` draws.
"use strict";

const META = JSON.parse(document.getElementById("jaxlm-meta").textContent);
const LIGHTMAP_GLSL = document.getElementById("jaxlm-lightmap-glsl").textContent;
const GL_BPTC = { 95: 0x8E8F, 96: 0x8E8E, 98: 0x8E8C };   // DXGI format -> BPTC internal format
const DXGI_R16G16_UINT = 35, DDS_HEADER_BYTES = 148;
// How a layout is sampled: JAXLM_lightmap's "sampling", the lightmap.glsl function.
const KINDS = { jaxlmSampleIndirect: 0, jaxlmSampleIdentity: 1, jaxlmSampleBlocks: 2 };
const KIND_INDIRECT = KINDS.jaxlmSampleIndirect, KIND_IDENTITY = KINDS.jaxlmSampleIdentity;

// ------------------------------------------------------------------------------- files
function loadScript(src) {
  return new Promise((resolve, reject) => {
    const script = document.createElement("script");
    script.src = src;
    script.onload = resolve;
    script.onerror = () => reject(new Error(`cannot load ${src}`));
    document.head.appendChild(script);
  });
}

function base64Bytes(text) {
  const raw = atob(text);
  const bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; ++i) bytes[i] = raw.charCodeAt(i);
  return bytes;
}

// A file of the viewer folder: fetched over http(s); from file:// (where fetch is refused)
// the same bytes come from META.dataScript, which sets window.JAXLM_FILES[name] (base64).
async function loadFile(name) {
  if (location.protocol === "file:") {
    if (!window.JAXLM_FILES) await loadScript(META.dataScript);
    return base64Bytes(window.JAXLM_FILES[name]);
  }
  const response = await fetch(name);
  if (!response.ok) throw new Error(`${name}: HTTP ${response.status}`);
  return new Uint8Array(await response.arrayBuffer());
}

function parseGlb(bytes) {
  const data = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  if (data.getUint32(0, true) !== 0x46546C67 || data.getUint32(4, true) !== 2) throw new Error("not a glTF 2.0 binary");
  const jsonLength = data.getUint32(12, true);
  const json = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + jsonLength)));
  const binStart = 20 + jsonLength;
  const binLength = data.getUint32(binStart, true);
  return { json, bin: bytes.subarray(binStart + 8, binStart + 8 + binLength) };
}

function viewBytes(glb, index) {
  const view = glb.json.bufferViews[index];
  const start = view.byteOffset || 0;
  return glb.bin.slice(start, start + view.byteLength);   // a copy: aligned for typed arrays
}

function accessorArray(glb, index) {
  const accessor = glb.json.accessors[index];
  const width = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4 }[accessor.type];
  const bytes = viewBytes(glb, accessor.bufferView);
  const Type = accessor.componentType === 5126 ? Float32Array : Uint32Array;
  return new Type(bytes.buffer, 0, accessor.count * width);
}

function parseDds(bytes) {
  const data = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  if (data.getUint32(0, true) !== 0x20534444 || data.getUint32(84, true) !== 0x30315844) throw new Error("not a DX10 DDS");
  return { format: data.getUint32(128, true), height: data.getUint32(12, true), width: data.getUint32(16, true),
           payload: bytes.subarray(DDS_HEADER_BYTES) };
}

// ------------------------------------------------------------------------------- textures
function newTexture(gl, filter) {
  const texture = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_2D, texture);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, filter);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, filter);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAX_LEVEL, 0);
  return texture;
}

function indirectionTexture(gl, width, height, xy) {   // xy: Uint16Array (W*H*2), per pixel (x, y)
  const texture = newTexture(gl, gl.NEAREST);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RG16UI, width, height, 0, gl.RG_INTEGER, gl.UNSIGNED_SHORT, xy);
  return texture;
}

function ddsTexture(gl, dds, filter) {
  if (dds.format === DXGI_R16G16_UINT) {
    const xy = new Uint16Array(dds.payload.slice().buffer);
    return indirectionTexture(gl, dds.width, dds.height, xy);
  }
  const texture = newTexture(gl, filter);
  gl.compressedTexImage2D(gl.TEXTURE_2D, 0, GL_BPTC[dds.format], dds.width, dds.height, 0, dds.payload);
  return texture;
}

function floatTexture(gl, width, height, rgb, type, filter) {   // rgb: Float32Array or Uint16Array (halves)
  const texture = newTexture(gl, filter);
  const internal = type === gl.FLOAT ? gl.RGB32F : gl.RGB16F;
  gl.texImage2D(gl.TEXTURE_2D, 0, internal, width, height, 0, gl.RGB, type, rgb);
  return texture;
}

// The textures of one layout entry of JAXLM_lightmap: per config the five maps, and the
// indirection or the identity UV scale. BC blocks go up as they are; without the extension
// the decoded half floats of fallback.bin (META.fallback) stand in.
function layoutTextures(gl, glb, entry, atlasSize, fallback) {
  const textures = glb.json.textures;
  const source = (index) => textures[index].extensions.MSFT_texture_dds.source;
  const dds = (index) => parseDds(viewBytes(glb, glb.json.images[source(index)].bufferView));
  const packed = entry.indirection !== null;
  const filter = packed ? gl.NEAREST : gl.LINEAR;
  const maps = {};
  for (const config of Object.keys(entry.maps)) {
    maps[config] = {};
    for (const [name, index] of Object.entries(entry.maps[config])) {
      if (fallback) {
        const plane = fallback.planes[entry.role][`${config}_${name}`];
        maps[config][name] = floatTexture(gl, entry.size[0], entry.size[1], plane, gl.HALF_FLOAT, filter);
      } else {
        maps[config][name] = ddsTexture(gl, dds(index), filter);
      }
    }
  }
  // The decoded halves hold values, not stored x*0.5+0.5: no direction decode then.
  const dirDecode = fallback ? { hq: [1, 0], lq: [1, 0] } : entry.directionDecode;
  return { kind: KINDS[entry.sampling], maps, dirDecode,
           indirection: packed ? ddsTexture(gl, dds(entry.indirection), gl.NEAREST) : null,
           uvScale: [atlasSize[0] / entry.size[0], atlasSize[1] / entry.size[1]], bytes: entry.bytes, entry };
}

// The float texels (JAXLM_lightmap "float": ten RGB planes of the baked atlas), sampled like
// a packed layout through an indirection that maps every pixel to itself: texelFetch of
// float32 data, filtered by the shipped function exactly as the reference does.
function floatTextures(gl, glb, extension) {
  const [width, height] = extension.atlasSize;
  const planes = new Float32Array(viewBytes(glb, extension.float.bufferView).buffer);
  const plane = width * height * 3;
  const maps = {};
  extension.float.textures.forEach((name, k) => {
    const [config, map] = name.split("_");
    maps[config] = maps[config] || {};
    maps[config][map] = floatTexture(gl, width, height, planes.subarray(k * plane, (k + 1) * plane), gl.FLOAT, gl.NEAREST);
  });
  const xy = new Uint16Array(width * height * 2);
  for (let y = 0; y < height; ++y) for (let x = 0; x < width; ++x) { xy[2 * (y * width + x)] = x; xy[2 * (y * width + x) + 1] = y; }
  const texels = META.texels;
  return { kind: KIND_INDIRECT, maps, dirDecode: { hq: [1, 0], lq: [1, 0] }, uvScale: [1, 1],
           indirection: indirectionTexture(gl, width, height, xy),
           bytes: { one: texels * 15 * 4, both: texels * 30 * 4 }, entry: { layout: "float32 texels" } };
}

// ------------------------------------------------------------------------------- shaders
const VERTEX_SHADER = `#version 300 es
in vec3 position;
in vec2 lightmapUv;
uniform mat4 viewProjection;
out vec2 vUv;
void main() {
    vUv = lightmapUv;
    gl_Position = viewProjection * vec4(position, 1.0);
}`;

// Two sample sets, a and b (the difference view draws |a - b|); each is a packed layout
// (jaxlmSampleIndirect), the blocks layout (jaxlmSampleBlocks) or the identity layout
// (jaxlmSampleIdentity) of the shipped GLSL.
function sampleSet(p) {
  return `
uniform int ${p}Kind;
uniform usampler2D ${p}Indirection;
uniform sampler2D ${p}Dir, ${p}Dom, ${p}B0, ${p}B1, ${p}B2;
uniform vec2 ${p}UvScale, ${p}DirDecode;
vec3 ${p}Lighting(vec2 uv) {
    JaxlmLightmap l;
    if (${p}Kind == ${KINDS.jaxlmSampleIndirect})
        l = jaxlmSampleIndirect(uv, ${p}Indirection, ${p}Dir, ${p}Dom, ${p}B0, ${p}B1, ${p}B2, ${p}DirDecode.x, ${p}DirDecode.y);
    else if (${p}Kind == ${KINDS.jaxlmSampleBlocks})
        l = jaxlmSampleBlocks(uv, atlasSize, ${p}Indirection, ${p}Dir, ${p}Dom, ${p}B0, ${p}B1, ${p}B2, ${p}DirDecode.x, ${p}DirDecode.y);
    else
        l = jaxlmSampleIdentity(uv, ${p}UvScale, ${p}Dir, ${p}Dom, ${p}B0, ${p}B1, ${p}B2, ${p}DirDecode.x, ${p}DirDecode.y);
    return jaxlmShade(l, vec3(0.0, 0.0, 1.0));   // no normal map: the RNM weights are 1/3
}`;
}

const FRAGMENT_SHADER = `#version 300 es
precision highp float;
precision highp int;
precision highp sampler2D;
precision highp usampler2D;
// ---- jaxlm/runtime/lightmap.glsl, as shipped
${LIGHTMAP_GLSL}
// ---- the viewer's wrapper
uniform ivec2 atlasSize;      // the baked (original) atlas, W x H
${sampleSet("a")}
${sampleSet("b")}
in vec2 vUv;
out vec4 color;
uniform bool difference;
uniform bool emissive;        // a lamp face lit in this config: shows pi * radiance
uniform vec3 emission;
uniform float exposure, differenceGain;
// jaxlm.rendering.shading.tonemap: exposure, Reinhard x/(1+x), the sRGB transfer curve.
vec3 tonemap(vec3 rgb, float scale) {
    vec3 x = max(rgb * scale, 0.0);
    x = x / (1.0 + x);
    return mix(1.055 * pow(x, vec3(1.0 / 2.4)) - 0.055, 12.92 * x, lessThanEqual(x, vec3(0.0031308)));
}
void main() {
    vec3 a = emissive ? emission : aLighting(vUv);
    if (difference) {
        vec3 b = emissive ? emission : bLighting(vUv);
        color = vec4(tonemap(abs(a - b), exposure * differenceGain), 1.0);
    } else {
        color = vec4(tonemap(a, exposure), 1.0);
    }
}`;

function compile(gl, type, source) {
  const shader = gl.createShader(type);
  gl.shaderSource(shader, source);
  gl.compileShader(shader);
  if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) throw new Error(`shader: ${gl.getShaderInfoLog(shader)}`);
  return shader;
}

function program(gl) {
  const prog = gl.createProgram();
  gl.attachShader(prog, compile(gl, gl.VERTEX_SHADER, VERTEX_SHADER));
  gl.attachShader(prog, compile(gl, gl.FRAGMENT_SHADER, FRAGMENT_SHADER));
  gl.bindAttribLocation(prog, 0, "position");
  gl.bindAttribLocation(prog, 1, "lightmapUv");
  gl.linkProgram(prog);
  if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error(`program: ${gl.getProgramInfoLog(prog)}`);
  return prog;
}

// ------------------------------------------------------------------------------- camera
const sub = (a, b) => a.map((v, i) => v - b[i]);
const add = (a, b) => a.map((v, i) => v + b[i]);
const scale = (a, s) => a.map((v) => v * s);
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const normalize = (a) => scale(a, 1 / Math.hypot(...a));

// jaxlm.rendering.view.primary_rays as a matrix: fov spans the smaller image axis, right =
// forward x up, the rasterized pixel centres are the rays' pixel centres. Column-major.
function viewProjection(camera, width, height, near, far) {
  const forward = normalize(sub(camera.target, camera.eye));
  let right = cross(forward, camera.up);
  if (Math.hypot(...right) < 1e-9) right = cross(forward, Math.abs(forward[2]) < 0.9 ? [0, 0, 1] : [1, 0, 0]);
  right = normalize(right);
  const up = cross(right, forward);
  const half = Math.tan((camera.fov * Math.PI) / 360);
  const sx = 1 / (half * width / Math.min(width, height)), sy = 1 / (half * height / Math.min(width, height));
  const a = (far + near) / (near - far), b = (2 * far * near) / (near - far);
  const e = camera.eye;
  const rows = [   // projection * view
    [sx * right[0], sx * right[1], sx * right[2], -sx * dot(right, e)],
    [sy * up[0], sy * up[1], sy * up[2], -sy * dot(up, e)],
    [-a * forward[0], -a * forward[1], -a * forward[2], a * dot(forward, e) + b],
    [forward[0], forward[1], forward[2], -dot(forward, e)],
  ];
  return new Float32Array([0, 1, 2, 3].flatMap((c) => rows.map((r) => r[c])));
}

// Orbit (turn around the target) and fly (turn around the eye, move with keys) controls.
class Controls {
  constructor(canvas, home, sceneRadius, onChange) {
    this.home = home;
    this.radius = sceneRadius;
    this.mode = "orbit";
    this.onChange = onChange;
    this.camera = Controls.copy(home);
    let last = null;
    canvas.addEventListener("pointerdown", (e) => { last = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); });
    canvas.addEventListener("pointerup", () => { last = null; });
    canvas.addEventListener("pointermove", (e) => {
      if (!last) return;
      this.turn((e.clientX - last[0]) * 0.005, (e.clientY - last[1]) * 0.005);
      last = [e.clientX, e.clientY];
    });
    canvas.addEventListener("wheel", (e) => { e.preventDefault(); this.zoom(Math.exp(e.deltaY * 0.001)); }, { passive: false });
    canvas.addEventListener("keydown", (e) => this.key(e.key.toLowerCase()));
  }
  static copy(camera) { return { ...camera, eye: [...camera.eye], target: [...camera.target], up: [...camera.up] }; }
  reset() { this.camera = Controls.copy(this.home); this.onChange(); }
  turn(dx, dy) {
    const c = this.camera;
    const pivot = this.mode === "orbit" ? c.target : c.eye;
    const other = this.mode === "orbit" ? c.eye : c.target;
    let offset = sub(other, pivot);
    const distance = Math.hypot(...offset);
    const sign = this.mode === "orbit" ? 1 : -1;
    let yaw = Math.atan2(offset[0], offset[2]) - sign * dx;
    let pitch = Math.asin(Math.max(-1, Math.min(1, offset[1] / distance))) + sign * dy;
    pitch = Math.max(-1.5, Math.min(1.5, pitch));
    offset = [distance * Math.cos(pitch) * Math.sin(yaw), distance * Math.sin(pitch), distance * Math.cos(pitch) * Math.cos(yaw)];
    if (this.mode === "orbit") c.eye = add(pivot, offset); else c.target = add(pivot, offset);
    this.onChange();
  }
  zoom(factor) {
    const c = this.camera;
    c.eye = add(c.target, scale(sub(c.eye, c.target), factor));
    this.onChange();
  }
  key(k) {
    if (this.mode !== "fly") return;
    const c = this.camera;
    const forward = normalize(sub(c.target, c.eye));
    const right = normalize(cross(forward, c.up));
    const step = { w: forward, s: scale(forward, -1), d: right, a: scale(right, -1), e: c.up, q: scale(c.up, -1) }[k];
    if (!step) return;
    const move = scale(step, this.radius * 0.05);
    c.eye = add(c.eye, move);
    c.target = add(c.target, move);
    this.onChange();
  }
}

// ------------------------------------------------------------------------------- viewer
class Viewer {
  constructor(canvas, glb, fallback) {
    const gl = canvas.getContext("webgl2", { antialias: false, preserveDrawingBuffer: true });
    if (!gl) throw new Error("this browser has no WebGL2");
    this.gl = gl;
    this.canvas = canvas;
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    this.extension = glb.json.extensions.JAXLM_lightmap;
    this.bptc = gl.getExtension("EXT_texture_compression_bptc") !== null;
    this.program = program(gl);
    this.meshes = this.uploadMesh(glb);
    const atlas = this.extension.atlasSize;
    const useFallback = this.bptc ? null : fallback;
    const byRole = {};
    for (const entry of this.extension.layouts) byRole[entry.role] = layoutTextures(gl, glb, entry, atlas, useFallback);
    // Without an identity entry the shipped layout is the identity one, or there is none to show.
    const shippedIsIdentity = byRole.shipped.kind === KIND_IDENTITY;
    this.layouts = { float: floatTextures(gl, glb, this.extension), optimized: byRole.shipped,
                     identity: byRole.identity || (shippedIsIdentity ? byRole.shipped : null) };
    document.getElementById("view-identity").disabled = this.layouts.identity === null;
    this.dummy = { uint: indirectionTexture(gl, 1, 1, new Uint16Array(2)),
                   float: floatTexture(gl, 1, 1, new Float32Array(3), gl.FLOAT, gl.NEAREST) };
    this.view = "optimized";
    this.config = "hq";
    this.controls = new Controls(canvas, META.camera, META.sceneRadius, () => this.draw());
  }

  uploadMesh(glb) {
    const gl = this.gl;
    const mesh = glb.json.meshes[0];
    const first = mesh.primitives[0].attributes;
    const buffer = (data, target) => { const b = gl.createBuffer(); gl.bindBuffer(target, b); gl.bufferData(target, data, gl.STATIC_DRAW); return b; };
    const vao = gl.createVertexArray();
    gl.bindVertexArray(vao);
    const attribute = (location, accessor, width) => {
      buffer(accessorArray(glb, accessor), gl.ARRAY_BUFFER);
      gl.enableVertexAttribArray(location);
      gl.vertexAttribPointer(location, width, gl.FLOAT, false, 0, 0);
    };
    attribute(0, first.POSITION, 3);
    attribute(1, first[`TEXCOORD_${this.extension.texCoord}`], 2);
    const primitives = mesh.primitives.map((p, k) => {
      const indices = accessorArray(glb, p.indices);
      return { vao, elements: buffer(indices, gl.ELEMENT_ARRAY_BUFFER), count: indices.length,
               lamp: this.extension.primitives[k].lampLighting };
    });
    gl.bindVertexArray(null);
    const position = glb.json.accessors[first.POSITION];
    this.bounds = [position.min, position.max];
    return primitives;
  }

  show(view) {
    if (!this.layouts[view] && view !== "difference") throw new Error(`no ${view} layout in this GLB`);
    this.view = view;
    this.draw();
  }

  bindSet(prefix, layout, firstUnit) {
    const gl = this.gl;
    const location = (name) => gl.getUniformLocation(this.program, prefix + name);
    const maps = layout ? layout.maps[this.config] : null;
    const samplers = [["Indirection", layout && layout.indirection, "uint"], ["Dir", maps && maps.dir, "float"],
                      ["Dom", maps && maps.dom, "float"], ["B0", maps && maps.b0, "float"],
                      ["B1", maps && maps.b1, "float"], ["B2", maps && maps.b2, "float"]];
    samplers.forEach(([name, texture, type], k) => {
      gl.activeTexture(gl.TEXTURE0 + firstUnit + k);
      gl.bindTexture(gl.TEXTURE_2D, texture || this.dummy[type]);   // every sampler its own unit
      gl.uniform1i(location(name), firstUnit + k);
    });
    gl.uniform1i(location("Kind"), layout ? layout.kind : KIND_INDIRECT);
    gl.uniform2fv(location("UvScale"), layout ? layout.uvScale : [1, 1]);
    gl.uniform2fv(location("DirDecode"), layout ? layout.dirDecode[this.config] : [1, 0]);
  }

  draw() {
    const gl = this.gl;
    const { width, height } = this.canvas;
    gl.viewport(0, 0, width, height);
    const bg = META.background;
    gl.clearColor(bg[0] / 255, bg[1] / 255, bg[2] / 255, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    gl.disable(gl.CULL_FACE);   // the reference's rays hit both sides
    gl.useProgram(this.program);
    const camera = this.controls.camera;
    const far = Math.hypot(...sub(camera.eye, camera.target)) + 2 * META.sceneRadius;
    gl.uniformMatrix4fv(gl.getUniformLocation(this.program, "viewProjection"), false,
                        viewProjection(camera, width, height, far * 1e-4, far));
    const difference = this.view === "difference";
    this.bindSet("a", this.layouts[difference ? "optimized" : this.view], 0);
    this.bindSet("b", difference ? this.layouts.float : null, 6);
    gl.uniform2iv(gl.getUniformLocation(this.program, "atlasSize"), this.extension.atlasSize);
    gl.uniform1i(gl.getUniformLocation(this.program, "difference"), difference ? 1 : 0);
    gl.uniform1f(gl.getUniformLocation(this.program, "exposure"), META.exposure[this.config]);
    gl.uniform1f(gl.getUniformLocation(this.program, "differenceGain"), META.differenceGain);
    for (const p of this.meshes) {
      const light = p.lamp ? p.lamp[this.config] : null;
      gl.uniform1i(gl.getUniformLocation(this.program, "emissive"), light ? 1 : 0);
      gl.uniform3fv(gl.getUniformLocation(this.program, "emission"), light || [0, 0, 0]);
      gl.bindVertexArray(p.vao);
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, p.elements);
      gl.drawElements(gl.TRIANGLES, p.count, gl.UNSIGNED_INT, 0);
    }
    gl.bindVertexArray(null);
    const error = gl.getError();
    if (error !== gl.NO_ERROR) console.error(`WebGL error 0x${error.toString(16)} drawing view ${this.view}`);
    this.readout();
  }

  readout() {
    const layout = this.layouts[this.view === "difference" ? "optimized" : this.view];
    const kib = (n) => `${(n / 1024).toFixed(1)} KiB`;
    const entry = layout.entry;
    const shipped = entry.role === "shipped" ? ", which OUT ships" : "";
    const lines = [`${this.view} view: layout ${entry.layout}${shipped}, config ${this.config}`,
                   `resident, ${this.config} only: ${kib(layout.bytes.one)} (${layout.bytes.one} bytes)`,
                   `resident, hq + lq: ${kib(layout.bytes.both)} (${layout.bytes.both} bytes)`];
    if (this.view === "optimized" && this.layouts.identity && this.layouts.identity !== layout) {
      const identity = this.layouts.identity.bytes;
      lines.push(`the identity layout: ${kib(identity.one)} one config, ${kib(identity.both)} both`);
    }
    if (this.view === "difference") lines.push(`|optimized - float| x ${META.differenceGain}, float32 texels: ${kib(this.layouts.float.bytes.one)} per config`);
    lines.push(this.bptc ? "GPU path: BC6H/BC7 blocks via EXT_texture_compression_bptc" : "fallback: decoded half floats");
    document.getElementById("readout").textContent = lines.join("\n");
    for (const b of document.querySelectorAll("[data-view]")) b.classList.toggle("active", b.dataset.view === this.view);
    for (const b of document.querySelectorAll("[data-config]")) b.classList.toggle("active", b.dataset.config === this.config);
    for (const b of document.querySelectorAll("[data-camera]")) b.classList.toggle("active", b.dataset.camera === this.controls.mode);
  }

  // Pixels of the last frame, top row first: base64 of RGB bytes (width * height * 3).
  pixels() {
    const gl = this.gl;
    const { width, height } = this.canvas;
    const rgba = new Uint8Array(width * height * 4);
    gl.readPixels(0, 0, width, height, gl.RGBA, gl.UNSIGNED_BYTE, rgba);
    let text = "";
    for (let y = height - 1; y >= 0; --y) {
      for (let x = 0; x < width; ++x) {
        const i = 4 * (y * width + x);
        text += String.fromCharCode(rgba[i], rgba[i + 1], rgba[i + 2]);
      }
    }
    return btoa(text);
  }
}

function notice(text, error = false) {
  const element = document.getElementById("notice");
  element.textContent = text;
  element.classList.toggle("error", error);
}

async function loadFallback() {
  const bytes = await loadFile(META.fallback.file);
  const planes = {};
  for (const [role, maps] of Object.entries(META.fallback.planes)) {
    planes[role] = {};
    for (const [name, [offset, count]] of Object.entries(maps)) planes[role][name] = new Uint16Array(bytes.slice(offset, offset + 2 * count).buffer);
  }
  return { planes };
}

async function start() {
  const glb = parseGlb(await loadFile(META.glb));
  const probe = document.createElement("canvas").getContext("webgl2");
  const bptc = probe !== null && probe.getExtension("EXT_texture_compression_bptc") !== null;
  const fallback = bptc ? null : await loadFallback();
  if (!bptc) notice("EXT_texture_compression_bptc is missing in this browser: showing decoded half floats instead of the BC6H/BC7 blocks");
  const viewer = new Viewer(document.getElementById("view"), glb, fallback);
  for (const b of document.querySelectorAll("[data-view]")) b.addEventListener("click", () => { viewer.show(b.dataset.view); });
  for (const b of document.querySelectorAll("[data-config]")) b.addEventListener("click", () => { viewer.config = b.dataset.config; viewer.draw(); });
  for (const b of document.querySelectorAll("[data-camera]")) b.addEventListener("click", () => { viewer.controls.mode = b.dataset.camera; viewer.draw(); });
  document.getElementById("camera-reset").addEventListener("click", () => viewer.controls.reset());
  viewer.draw();
  return viewer;
}

// window.jaxlmViewer resolves to the Viewer once the first frame is drawn (the tests use it).
window.jaxlmViewer = start().catch((error) => {
  notice(`cannot show this level: ${error.message}`, true);
  console.error(error);
  throw error;
});
