/**
 * Loader of a baked asset (docs/asset-format.md): manifest.json, mlp.json, the mesh of each page
 * (format 2: binary, UVs from the atlas rule; format 1: OBJ) and its two feature PNGs, with byte
 * progress and readable errors.
 *
 * PNGs are decoded with createImageBitmap({premultiplyAlpha: 'none', colorSpaceConversion:
 * 'none'}): alpha is a feature, not a transparency, and the bytes must reach the GPU unchanged.
 */

import { MlpError, parseMlp, type MlpLayer } from './shaders';

export const ASSET_FORMAT = 'heritage-nerf-asset';
export const ASSET_VERSION = 2;
/** Versions this viewer reads: 1 had an OBJ per page, 2 a binary mesh. */
export const ASSET_READS = [1, 2];

export interface PageInfo {
  mesh?: string; // format 2
  vertices?: number; // format 2
  obj?: string; // format 1
  feat0: string;
  feat1: string;
  quads: number;
  width: number;
  height: number;
  sky?: boolean; // the sky's quads (a cube where the model's grid ends): hidden when looked at from outside
}

export interface Manifest {
  format: string;
  version: number;
  pages: PageInfo[];
  patch: number;
  supersample: number;
  background: [number, number, number];
  mlp: { file?: string; layers?: number[] };
  texture?: { filter?: string; [key: string]: unknown };
  cube?: { centre: number[]; half: number };
  scene_box?: number[][];
  counts?: Record<string, number>;
  bytes?: Record<string, number>;
  [key: string]: unknown;
}

export interface PageData {
  info: PageInfo;
  positions: Float32Array; // [V * 3]
  uvs: Float32Array; // [V * 2]
  index: Uint32Array | null; // [T * 3], or null when positions/uvs are already per corner
  triangles: number;
  feat0: ImageBitmap;
  feat1: ImageBitmap;
}

export interface LoadedAsset {
  base: string;
  manifest: Manifest;
  mlp: MlpLayer[];
  pages: PageData[];
  triangles: number;
}

export class AssetError extends Error {}

export type Progress = (loaded: number, total: number, what: string) => void;

async function fetchBytes(url: string, onBytes: (n: number) => void): Promise<Uint8Array> {
  let res: Response;
  try {
    res = await fetch(url);
  } catch (e) {
    throw new AssetError(`${url}: the server cannot be reached (${(e as Error).message})`);
  }
  if (!res.ok) throw new AssetError(`${url}: ${res.status} ${res.statusText || 'error'}`);
  if (!res.body) {
    const buf = new Uint8Array(await res.arrayBuffer());
    onBytes(buf.length);
    return buf;
  }
  const reader = res.body.getReader();
  const chunks: Uint8Array[] = [];
  let size = 0;
  for (;;) {
    const { done, value } = await reader.read();
    if (done) break;
    chunks.push(value);
    size += value.length;
    onBytes(value.length);
  }
  const out = new Uint8Array(size);
  let at = 0;
  for (const c of chunks) {
    out.set(c, at);
    at += c.length;
  }
  return out;
}

function parseJson(bytes: Uint8Array, where: string): Record<string, unknown> {
  try {
    return JSON.parse(new TextDecoder().decode(bytes));
  } catch (e) {
    throw new AssetError(`${where} is not valid JSON (${(e as Error).message})`);
  }
}

/** How fragments read their texels (docs/asset-format.md, "Texel filter"). */
export const TEXEL_FILTERS = ['nearest', 'bilinear'];

/** The manifest's texel filter; `nearest` for one that names none (assets baked before it). */
export function texelFilter(m: Manifest): string {
  const t = m.texture;
  return t && typeof t === 'object' && typeof t.filter === 'string' ? t.filter : 'nearest';
}

export function checkManifest(d: Record<string, unknown>, where = 'manifest.json'): Manifest {
  if (d.format !== ASSET_FORMAT) throw new AssetError(`${where} is not a ${ASSET_FORMAT} manifest`);
  if (!ASSET_READS.includes(d.version as number)) {
    throw new AssetError(`${where} has format version ${String(d.version)}; this viewer reads versions ${ASSET_READS.join(', ')}`);
  }
  const missing = ['pages', 'patch', 'mlp', 'background', 'supersample'].filter((k) => !(k in d));
  if (missing.length) throw new AssetError(`${where} lacks ${missing.join(', ')}`);
  const pages = d.pages;
  if (!Array.isArray(pages)) throw new AssetError(`${where}: pages must be a list`);
  pages.forEach((p, i) => {
    const keys = d.version === 1 ? ['obj'] : ['mesh', 'vertices'];
    for (const k of [...keys, 'feat0', 'feat1', 'quads', 'width', 'height']) {
      if (!(k in p)) throw new AssetError(`${where}: page ${i} lacks "${k}"`);
    }
  });
  const filter = texelFilter(d as unknown as Manifest);
  if (!TEXEL_FILTERS.includes(filter)) {
    throw new AssetError(`${where}: texture filter "${filter}" is not one this viewer reads (${TEXEL_FILTERS.join(', ')}); update the viewer, or bake again`);
  }
  const bg = d.background;
  if (!Array.isArray(bg) || bg.length !== 3) throw new AssetError(`${where}: background must be [r, g, b]`);
  const ss = d.supersample;
  if (!Number.isInteger(ss) || (ss as number) < 1 || (ss as number) > 4) {
    throw new AssetError(`${where}: supersample must be an integer in 1..4`);
  }
  return d as unknown as Manifest;
}

/**
 * Parse the OBJ subset of the format: `v x y z`, `vt u v`, `f a/a' b/b' c/c'` (1-based, triangles).
 * Returns shared vertices and an index when every corner uses the same v and vt index (our
 * baker's layout), per-corner arrays otherwise.
 */
export function parseObj(text: string, where: string) {
  const v: number[] = [];
  const vt: number[] = [];
  const fv: number[] = [];
  const ft: number[] = [];
  let same = true;
  const lines = text.split('\n');
  for (let li = 0; li < lines.length; li++) {
    const line = lines[li];
    const c0 = line.charCodeAt(0);
    if (c0 === 118 /* v */) {
      const p = line.trim().split(/\s+/);
      if (p[0] === 'v') v.push(+p[1], +p[2], +p[3]);
      else if (p[0] === 'vt') vt.push(+p[1], +p[2]);
    } else if (c0 === 102 /* f */) {
      const p = line.trim().split(/\s+/);
      if (p.length !== 4) throw new AssetError(`${where}: line ${li + 1}: faces must be triangles 'f v/vt v/vt v/vt'`);
      for (let k = 1; k < 4; k++) {
        const s = p[k].split('/');
        const a = parseInt(s[0], 10) - 1;
        const b = parseInt(s[1], 10) - 1;
        if (!(a >= 0 && b >= 0)) throw new AssetError(`${where}: line ${li + 1}: corners need positive v/vt indices`);
        fv.push(a);
        ft.push(b);
        if (a !== b) same = false;
      }
    }
  }
  const nv = v.length / 3;
  const nt = vt.length / 2;
  if (v.some((x) => !Number.isFinite(x)) || vt.some((x) => !Number.isFinite(x))) {
    throw new AssetError(`${where}: unreadable vertex line`);
  }
  for (let i = 0; i < fv.length; i++) {
    if (fv[i] >= nv || ft[i] >= nt) throw new AssetError(`${where}: face index out of range`);
  }
  const triangles = fv.length / 3;
  if (same && nv === nt) {
    return { positions: new Float32Array(v), uvs: new Float32Array(vt), index: Uint32Array.from(fv), triangles };
  }
  const positions = new Float32Array(fv.length * 3);
  const uvs = new Float32Array(fv.length * 2);
  for (let i = 0; i < fv.length; i++) {
    positions.set(v.slice(3 * fv[i], 3 * fv[i] + 3), 3 * i);
    uvs.set(vt.slice(2 * ft[i], 2 * ft[i] + 2), 2 * i);
  }
  return { positions, uvs, index: null, triangles };
}

/**
 * Decode a format-2 page mesh (docs/asset-format.md): float32 [vertices, 3] positions, then uint32
 * [quads, 4] corner indices V00, V10, V11, V01 (little-endian). Quad k owns atlas patch k
 * (column k mod cols, row k div cols, cols = width / P); corner (s, t) gets
 * u = (x0 + 0.5 + s (P-1)) / W, v = 1 - (y0 + 0.5 + t (P-1)) / H. Returns 4 vertices per quad and
 * the index of its triangles (V00, V10, V11), (V00, V11, V01).
 */
export function parseMesh(bytes: Uint8Array, info: PageInfo, patch: number, where: string) {
  const q = info.quads;
  const nv = info.vertices ?? -1;
  const want = nv * 12 + q * 16;
  if (!(nv >= 0) || bytes.length !== want) {
    throw new AssetError(`${where} has ${bytes.length} bytes; ${nv} vertices and ${q} quads need ${want}`);
  }
  const W = info.width;
  const H = info.height;
  const cols = Math.floor(W / patch);
  if (patch < 2 || W % patch || H % patch || cols * (H / patch) < q) {
    throw new AssetError(`${where}: a ${W}x${H} page of ${patch}-texel patches cannot hold ${q} quads`);
  }
  // copy out of the fetch buffer: typed views need 4-byte alignment
  const buf = bytes.slice().buffer;
  const v = new Float32Array(buf, 0, nv * 3);
  const corner = new Uint32Array(buf, nv * 12, q * 4);
  const positions = new Float32Array(q * 12);
  const uvs = new Float32Array(q * 8);
  const index = new Uint32Array(q * 6);
  const ST = [0, 0, 1, 0, 1, 1, 0, 1];
  for (let k = 0; k < q; k++) {
    const x0 = (k % cols) * patch;
    const y0 = Math.floor(k / cols) * patch;
    for (let c = 0; c < 4; c++) {
      const a = corner[4 * k + c];
      if (a >= nv) throw new AssetError(`${where}: corner index ${a} out of range (${nv} vertices)`);
      const o = 4 * k + c;
      positions[3 * o] = v[3 * a];
      positions[3 * o + 1] = v[3 * a + 1];
      positions[3 * o + 2] = v[3 * a + 2];
      uvs[2 * o] = (x0 + 0.5 + ST[2 * c] * (patch - 1)) / W;
      uvs[2 * o + 1] = 1 - (y0 + 0.5 + ST[2 * c + 1] * (patch - 1)) / H;
    }
    index.set([4 * k, 4 * k + 1, 4 * k + 2, 4 * k, 4 * k + 2, 4 * k + 3], 6 * k);
  }
  if (!positions.every(Number.isFinite)) throw new AssetError(`${where}: a position is not finite`);
  return { positions, uvs, index, triangles: 2 * q };
}

async function decodePng(bytes: Uint8Array, name: string, w: number, h: number): Promise<ImageBitmap> {
  let bmp: ImageBitmap;
  try {
    bmp = await createImageBitmap(new Blob([bytes as BlobPart], { type: 'image/png' }), {
      premultiplyAlpha: 'none', colorSpaceConversion: 'none', imageOrientation: 'from-image',
    });
  } catch (e) {
    throw new AssetError(`${name}: unreadable PNG (${(e as Error).message})`);
  }
  if (bmp.width !== w || bmp.height !== h) {
    throw new AssetError(`${name} is ${bmp.width}x${bmp.height}, the manifest says ${w}x${h}`);
  }
  return bmp;
}

/** Load the asset at `base` (a URL ending in '/'), reporting progress in bytes. */
export async function loadAsset(base: string, progress: Progress = () => {}): Promise<LoadedAsset> {
  if (!base.endsWith('/')) base += '/';
  let loaded = 0;
  let total = 0;
  const tick = (what: string) => (n: number) => {
    loaded += n;
    progress(loaded, Math.max(total, loaded), what);
  };
  const manifestUrl = `${base}manifest.json`;
  let raw: Uint8Array;
  try {
    raw = await fetchBytes(manifestUrl, tick('manifest.json'));
  } catch (e) {
    throw new AssetError(`No baked asset at ${base}: ${(e as Error).message}. Make one with "hnerf bake".`);
  }
  const manifest = checkManifest(parseJson(raw, 'manifest.json'));
  total = loaded + Object.values(manifest.bytes ?? {}).reduce((a, b) => a + b, 0);
  const mlpFile = manifest.mlp.file ?? 'mlp.json';
  const mlpBytes = await fetchBytes(base + mlpFile, tick(mlpFile));
  let mlp: MlpLayer[];
  try {
    mlp = parseMlp(parseJson(mlpBytes, mlpFile), manifest.mlp.layers);
  } catch (e) {
    if (e instanceof MlpError) throw new AssetError(e.message);
    throw e;
  }
  const pages = await Promise.all(manifest.pages.map(async (info, i): Promise<PageData> => {
    const geoName = (info.mesh ?? info.obj) as string;
    const [geoBytes, f0, f1] = await Promise.all([
      fetchBytes(base + geoName, tick(geoName)),
      fetchBytes(base + info.feat0, tick(info.feat0)),
      fetchBytes(base + info.feat1, tick(info.feat1)),
    ]);
    const geo = info.mesh
      ? parseMesh(geoBytes, info, manifest.patch, geoName)
      : parseObj(new TextDecoder().decode(geoBytes), geoName);
    if (geo.triangles !== 2 * info.quads) {
      throw new AssetError(`${geoName} has ${geo.triangles} triangles, the manifest says ${info.quads} quads (page ${i})`);
    }
    const [feat0, feat1] = await Promise.all([
      decodePng(f0, info.feat0, info.width, info.height),
      decodePng(f1, info.feat1, info.width, info.height),
    ]);
    return { info, ...geo, feat0, feat1 };
  }));
  const triangles = pages.reduce((a, p) => a + p.triangles, 0);
  progress(total, total, 'done');
  return { base, manifest, mlp, pages, triangles };
}
