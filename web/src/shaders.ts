/**
 * GLSL of the two passes (docs/asset-format.md, "Rendering"), and the colour MLP compiled from
 * mlp.json into straight-line vec4/mat4 code (weights as constants).
 *
 * Pass 1 (per sub-sample, G-buffer of 3 targets):
 *   g0 = feat0 (RGBA8), g1 = feat1 (RGBA8), g2 = (unit view direction, distance) (RGBA32F).
 *   The texel is the reference renderer's: (floor(u W), floor((1 - v) H)) from the PNG's top row,
 *   read with texelFetch from a texture uploaded without flipping, so neither the sampler's
 *   sub-texel rounding nor UNPACK_FLIP_Y decide it. Empty texels (feat0.r == 0) are discarded.
 *   With the manifest's `bilinear` filter the features written are the blend of the four texel
 *   centres around the UV inside that texel's patch, weighted bilinearly over the occupied ones
 *   (render/reference.texel_features, by hand with texelFetch: the sampler's LINEAR would mix
 *   in empty texels and a neighbouring patch).
 * Pass 2 (per pixel): mean features and summed directions of the covered sub-samples, the MLP
 *   once, coverage blend with the background.
 */

export interface MlpLayer {
  weights: number[][]; // [in][out]
  bias: number[]; // [out]
}

export class MlpError extends Error {}

/** `mlp.json` -> layers, checking that the shapes chain (11 -> ... -> 3). */
export function parseMlp(d: Record<string, unknown>, expected?: number[]): MlpLayer[] {
  const layers: MlpLayer[] = [];
  for (let i = 0; `${i}_weights` in d; i++) {
    const w = d[`${i}_weights`] as number[][];
    const b = d[`${i}_bias`] as number[];
    if (!Array.isArray(w) || !Array.isArray(b) || w.length === 0 || !w.every((r) => Array.isArray(r) && r.length === b.length)) {
      throw new MlpError(`mlp.json: layer ${i} has inconsistent shapes`);
    }
    if (layers.length && layers[layers.length - 1].bias.length !== w.length) {
      throw new MlpError(`mlp.json: layer ${i} takes ${w.length} inputs, the previous layer gives ${layers[layers.length - 1].bias.length}`);
    }
    layers.push({ weights: w, bias: b });
  }
  if (!layers.length) throw new MlpError('mlp.json has no layers (expected 0_weights, 0_bias, ...)');
  const widths = [layers[0].weights.length, ...layers.map((l) => l.bias.length)];
  if (widths[0] !== 11) throw new MlpError(`mlp.json takes ${widths[0]} inputs; the viewer feeds 8 features + 3 direction`);
  if (widths[widths.length - 1] !== 3) throw new MlpError(`mlp.json gives ${widths[widths.length - 1]} outputs, not 3 (RGB)`);
  if (expected && expected.join(',') !== widths.join(',')) {
    throw new MlpError(`mlp.json has layers ${widths.join('-')}, the manifest says ${expected.join('-')}`);
  }
  return layers;
}

function lit(x: number): string {
  if (!Number.isFinite(x)) throw new MlpError('mlp.json holds a non-finite weight');
  const s = Math.fround(x).toPrecision(9);
  return s.includes('.') || s.includes('e') ? s : `${s}.0`;
}

/**
 * GLSL function `vec3 mlp(vec4 x0, vec4 x1, vec4 x2)` (x0 = features 0..3, x1 = 4..7,
 * x2 = (direction, 0)): ReLU between layers, sigmoid at the end, as render/reference.colour_mlp.
 */
export function mlpGlsl(layers: MlpLayer[]): string {
  const lines: string[] = ['vec3 mlp(vec4 x0, vec4 x1, vec4 x2) {'];
  let inputs = ['x0', 'x1', 'x2'];
  layers.forEach((layer, li) => {
    const nIn = layer.weights.length;
    const nOut = layer.bias.length;
    const blocks = Math.ceil(nOut / 4);
    const outs: string[] = [];
    for (let k = 0; k < blocks; k++) {
      const b = [0, 1, 2, 3].map((r) => (4 * k + r < nOut ? layer.bias[4 * k + r] : 0));
      const terms = [`vec4(${b.map(lit).join(', ')})`];
      inputs.forEach((name, j) => {
        // mat4 columns are inputs 4j..4j+3, rows outputs 4k..4k+3: y = M x
        const m: string[] = [];
        for (let c = 0; c < 4; c++) {
          for (let r = 0; r < 4; r++) {
            const i = 4 * j + c;
            const o = 4 * k + r;
            m.push(lit(i < nIn && o < nOut ? layer.weights[i][o] : 0));
          }
        }
        terms.push(`mat4(${m.join(', ')}) * ${name}`);
      });
      const name = `h${li}_${k}`;
      const last = li === layers.length - 1;
      const sum = terms.join('\n      + ');
      lines.push(`  vec4 ${name} = ${last ? sum : `max(${sum}, 0.0)`};`);
      outs.push(name);
    }
    inputs = outs;
  });
  lines.push(`  return 1.0 / (1.0 + exp(-${inputs[0]}.xyz));`, '}');
  return lines.join('\n');
}

export const GBUFFER_VERT = /* glsl */ `
precision highp float;
uniform mat4 modelMatrix;
uniform mat4 viewMatrix;
uniform mat4 projectionMatrix;
in vec3 position;
in vec2 uv;
out vec2 vUv;
out vec3 vWorld;
void main() {
  vec4 w = modelMatrix * vec4(position, 1.0);
  vUv = uv;
  vWorld = w.xyz;
  gl_Position = projectionMatrix * viewMatrix * w;
}`;

/**
 * The section plane (section.ts): `clipMode` 0 off, 1 hide the side the normal points to
 * (dot(n, P) > offset), 2 a slab (keep offset - thickness <= dot(n, P) <= offset). Shared by the
 * G-buffer and the evidence pass, so picking, shading and the overlay all see the same cut.
 */
export const CLIP_GLSL = /* glsl */ `
uniform int clipMode;
uniform vec4 clipPlane;
uniform float clipSlab;
bool clipped(vec3 p) {
  if (clipMode == 0) return false;
  float s = dot(clipPlane.xyz, p) - clipPlane.w;
  return s > 0.0 || (clipMode == 2 && s < -clipSlab);
}`;

export const GBUFFER_FRAG = /* glsl */ `
precision highp float;
precision highp int;
uniform sampler2D feat0;
uniform sampler2D feat1;
uniform vec2 pageSize;
uniform vec3 eye;
uniform float patchSize;
uniform int bilinear;
in vec2 vUv;
in vec3 vWorld;
layout(location = 0) out vec4 g0;
layout(location = 1) out vec4 g1;
layout(location = 2) out vec4 g2;
${CLIP_GLSL}
void main() {
  if (clipped(vWorld)) discard;
  vec2 p = vec2(vUv.x, 1.0 - vUv.y) * pageSize;
  vec2 xy = clamp(floor(p), vec2(0.0), pageSize - 1.0);
  ivec2 texel = ivec2(xy);
  vec4 a = texelFetch(feat0, texel, 0);
  if (a.r <= 0.0) discard;
  vec3 ray = vWorld - eye;
  float t = length(ray);
  g0 = a;
  g1 = texelFetch(feat1, texel, 0);
  if (bilinear == 1) {
    vec2 o = floor(xy / patchSize) * patchSize;  // the nearest texel's patch
    vec2 l = clamp(p - 0.5 - o, vec2(0.0), vec2(patchSize - 1.0));
    vec2 k = min(floor(l), vec2(patchSize - 2.0));
    vec2 f = l - k;
    ivec2 c = ivec2(o + k);
    vec4 a0 = texelFetch(feat0, c, 0), a1 = texelFetch(feat0, c + ivec2(1, 0), 0);
    vec4 a2 = texelFetch(feat0, c + ivec2(0, 1), 0), a3 = texelFetch(feat0, c + ivec2(1, 1), 0);
    vec4 w = vec4((1.0 - f.x) * (1.0 - f.y), f.x * (1.0 - f.y), (1.0 - f.x) * f.y, f.x * f.y)
      * vec4(greaterThan(vec4(a0.r, a1.r, a2.r, a3.r), vec4(0.0)));
    float s = w.x + w.y + w.z + w.w;
    if (s > 0.0) {
      w /= s;
      g0 = w.x * a0 + w.y * a1 + w.z * a2 + w.w * a3;
      g1 = w.x * texelFetch(feat1, c, 0) + w.y * texelFetch(feat1, c + ivec2(1, 0), 0)
        + w.z * texelFetch(feat1, c + ivec2(0, 1), 0) + w.w * texelFetch(feat1, c + ivec2(1, 1), 0);
    }
  }
  g2 = vec4(ray / t, t);
}`;

export const QUAD_VERT = /* glsl */ `
precision highp float;
in vec3 position;
void main() { gl_Position = vec4(position.xy, 0.0, 1.0); }`;

/**
 * Pass 2; `supersample` is compiled in. Modes: 0 rgb, 1 depth (grey = 1 - normalised distance),
 * 2 surface (grey Lambert shading of normals from the G-buffer's positions `normalStep` pixels
 * apart, light `light`).
 * `evidence` 1 tints by the evidence pass's texel `ev` (overlay.ts): red below 2 views, yellow 2-4.
 */
export function resolveFrag(layers: MlpLayer[], supersample: number): string {
  return /* glsl */ `
precision highp float;
precision highp int;
uniform sampler2D g0;
uniform sampler2D g1;
uniform sampler2D g2;
uniform sampler2D ev;
uniform vec3 background;
uniform int mode;
uniform int evidence;
uniform vec3 light;
uniform int normalStep;
uniform vec2 depthRange;
out vec4 colour;
const int S = ${supersample};
${mlpGlsl(layers)}
// mean position (relative to the eye) of the covered sub-samples of output pixel p
bool posAt(ivec2 p, out vec3 pos) {
  pos = vec3(0.0);
  float n = 0.0;
  for (int j = 0; j < S; j++) {
    for (int i = 0; i < S; i++) {
      ivec2 q = p * S + ivec2(i, j);
      if (texelFetch(g0, q, 0).r > 0.0) {
        vec4 d = texelFetch(g2, q, 0);
        pos += d.xyz * d.w;
        n += 1.0;
      }
    }
  }
  pos /= max(n, 1.0);
  return n > 0.0;
}
// one-sided difference along +-step: the side whose neighbour is nearer (no normals across edges)
vec3 tangent(ivec2 p, ivec2 step, vec3 c) {
  vec3 a; vec3 b;
  bool ha = posAt(p + step, a);
  bool hb = posAt(p - step, b);
  if (ha && hb) return length(a - c) < length(c - b) ? a - c : c - b;
  if (ha) return a - c;
  if (hb) return c - b;
  return vec3(0.0);
}
vec3 tint(vec3 rgb) {
  if (evidence == 0) return rgb;
  vec4 e = texelFetch(ev, ivec2(gl_FragCoord.xy), 0);
  if (e.a <= 0.0) return rgb; // A > 0: a used slot
  float views = floor(e.r * 255.0 + 0.5);
  if (views < 2.0) return mix(rgb, vec3(1.0, 0.0, 0.0), 0.6);
  if (views <= 4.0) return mix(rgb, vec3(1.0, 1.0, 0.0), 0.6);
  return rgb;
}
void main() {
  ivec2 base = ivec2(gl_FragCoord.xy) * S;
  vec4 f0 = vec4(0.0);
  vec4 f1 = vec4(0.0);
  vec3 dir = vec3(0.0);
  float dist = 0.0;
  float n = 0.0;
  for (int j = 0; j < S; j++) {
    for (int i = 0; i < S; i++) {
      ivec2 q = base + ivec2(i, j);
      vec4 a = texelFetch(g0, q, 0);
      if (a.r > 0.0) {
        vec4 d = texelFetch(g2, q, 0);
        f0 += a;
        f1 += texelFetch(g1, q, 0);
        dir += d.xyz;
        dist += d.w;
        n += 1.0;
      }
    }
  }
  float cov = n / float(S * S);
  if (mode == 1) {
    float z = n > 0.0 ? clamp((dist / max(n, 1.0) - depthRange.x) / (depthRange.y - depthRange.x), 0.0, 1.0) : 1.0;
    colour = vec4(vec3(cov * (1.0 - z)), 1.0);
    return;
  }
  vec3 rgb = vec3(0.0);
  if (mode == 2 && n > 0.0) {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec3 c;
    posAt(p, c);
    // differences over normalStep pixels: 1 shows every facet of the quads, more smooths them out
    vec3 nrm = cross(tangent(p, ivec2(normalStep, 0), c), tangent(p, ivec2(0, normalStep), c));
    float len = length(nrm);
    nrm = len > 0.0 ? nrm / len : -normalize(dir);
    if (dot(nrm, c) > 0.0) nrm = -nrm; // face the viewer
    rgb = vec3(0.12 + 0.88 * max(dot(nrm, light), 0.0));
  } else if (n > 0.0) {
    rgb = mlp(f0 / n, f1 / n, vec4(normalize(dir), 0.0));
  }
  colour = vec4(tint(cov * rgb + (1.0 - cov) * background), 1.0);
}`;
}
