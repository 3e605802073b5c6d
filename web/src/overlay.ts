/**
 * The evidence overlay: where the training photos were too few. The asset's manifest may list an
 * evidence map per page (docs/asset-format.md, "evidence": RGBA8, one texel per quad patch, R =
 * views that saw the quad first, G,B = best pixels per unit x 4 as 16 bits, A = 255 used). A
 * second geometry pass draws each fragment's evidence texel (NEAREST at its own UV, the feature
 * textures' row rule) into a target at output resolution, with the same section cut; the resolve
 * then tints red below 2 views and yellow at 2-4 (shaders.ts, `tint`). Hovering reads the texel
 * back for the views and px/cm readout. The weakly seen regions are read from the bake's
 * `weak_regions.json` (grouped once, in Python), never regrouped here.
 */

import * as THREE from 'three';

import { CLIP_GLSL, GBUFFER_VERT } from './shaders';
import type { ScaleInfo } from './units';
import type { Viewer } from './viewer';

export interface EvidenceInfo {
  pages: string[];
  views_channel?: string;
  px_per_unit?: string;
  train_views?: number;
  downscale?: number;
}

/** A part of the model few training photos saw, as the bake's `weak_regions.json` lists it
 *  (grouped once, in Python: heritage_nerf/measure/weak_list.py). */
export interface WeakRegion {
  centre: [number, number, number];
  /** Quads in it seen by at most `max_views` photos. */
  quads: number;
  /** Mean training photos per quad. */
  views: number;
  /** A camera that sees it: eye, the point it looks at, vertical fov (degrees). */
  camera: { position: [number, number, number]; look_at: [number, number, number]; fov_y?: number };
  /** The nearest training photo, and what to do there. */
  photo?: string;
  advice?: string;
  /** Its thumbnail (a PNG beside the asset), weak quads tinted. */
  thumbnail?: string;
}

export const WEAK_FORMAT = 'heritage-nerf-weak-regions';
export const NO_WEAK_LIST = 'This asset has no list of weakly seen regions (weak_regions.json): hnerf bake and the platform write one with every bake; bake it again to get it.';

/** `doc` (a parsed weak_regions.json) if it is `manifest`'s; throws saying what to do. */
export function checkRegionList(doc: unknown, manifest: Record<string, unknown>): WeakRegion[] {
  const d = doc as { format?: string; version?: number; asset?: { bytes?: Record<string, number>; quads?: number }; regions?: unknown } | null;
  if (!d || d.format !== WEAK_FORMAT) throw new Error(`weak_regions.json is not a ${WEAK_FORMAT} file: process the photos again to rewrite it.`);
  if (d.version !== 1) throw new Error(`weak_regions.json is version ${String(d.version)}; this viewer reads version 1.`);
  const bytes = (manifest.bytes ?? {}) as Record<string, number>;
  const quads = ((manifest.pages ?? []) as Array<{ quads: number }>).reduce((a, p) => a + Number(p.quads), 0);
  const theirs = d.asset?.bytes ?? {};
  const same = d.asset?.quads === quads && Object.keys(bytes).length === Object.keys(theirs).length
    && Object.entries(bytes).every(([k, v]) => theirs[k] === v);
  if (!same) throw new Error('weak_regions.json belongs to another asset (its file sizes or quad count differ from manifest.json\'s): it was copied from another bake. Bake this asset again to list its own regions. No region is shown.');
  if (!Array.isArray(d.regions)) throw new Error('weak_regions.json has no regions list: process the photos again.');
  return d.regions as WeakRegion[];
}

export interface EvidenceTexel {
  views: number;
  /** Best pixels per scene unit (the (G*256+B)/4 of the texel). */
  pxPerUnit: number;
}

export const NO_EVIDENCE = 'This asset has no evidence map: re-bake it with this hnerf to see where the photos were too few.';

const EVIDENCE_FRAG = /* glsl */ `
precision highp float;
precision highp int;
uniform sampler2D feat0;
uniform sampler2D evid;
uniform vec2 pageSize;
uniform vec2 evSize;
in vec2 vUv;
in vec3 vWorld;
out vec4 colour;
${CLIP_GLSL}
void main() {
  if (clipped(vWorld)) discard;
  vec2 uv = vec2(vUv.x, 1.0 - vUv.y);
  ivec2 texel = ivec2(clamp(floor(uv * pageSize), vec2(0.0), pageSize - 1.0));
  if (texelFetch(feat0, texel, 0).r <= 0.0) discard; // a hole in the G-buffer too
  colour = texelFetch(evid, ivec2(clamp(floor(uv * evSize), vec2(0.0), evSize - 1.0)), 0);
}`;

/** The evidence info of a manifest, or null when it has none (or a malformed one). */
export function evidenceOf(manifest: Record<string, unknown>, pages: number): EvidenceInfo | null {
  const e = manifest.evidence as EvidenceInfo | undefined;
  if (!e || typeof e !== 'object' || !Array.isArray(e.pages) || e.pages.length !== pages) return null;
  return e.pages.every((p) => typeof p === 'string' && p && !p.includes('/')) ? e : null;
}

export class EvidenceOverlay {
  readonly info: EvidenceInfo | null;
  on = false;
  /** Called after every setOn (a tour step turns it on or off too: the panel's switch follows). */
  readonly onChange: Array<(on: boolean) => void> = [];
  private readonly scene = new THREE.Scene();
  private target: THREE.WebGLRenderTarget | null = null;
  private loaded: Promise<void> | null = null;

  constructor(private readonly viewer: Viewer) {
    const asset = viewer.asset;
    this.info = asset ? evidenceOf(asset.manifest, asset.pages.length) : null;
    viewer.beforeResolve.push((r) => this.pass(r));
  }

  get available(): boolean {
    return this.info !== null;
  }

  /** Turn the overlay on (loading the evidence PNGs the first time) or off. */
  async setOn(on: boolean): Promise<void> {
    if (on && !this.info) throw new Error(NO_EVIDENCE);
    if (on) await (this.loaded ??= this.load());
    this.on = on;
    this.viewer.shadeUniforms.evidence.value = on ? 1 : 0;
    for (const f of this.onChange) f(on);
  }

  private async load(): Promise<void> {
    const asset = this.viewer.asset!;
    const P = asset.manifest.patch;
    await Promise.all(this.info!.pages.map(async (name, i) => {
      const page = asset.pages[i];
      const res = await fetch(asset.base + name);
      if (!res.ok) throw new Error(`${name}: ${res.status} ${res.statusText}`);
      const bmp = await createImageBitmap(await res.blob(), { premultiplyAlpha: 'none', colorSpaceConversion: 'none' });
      const cols = Math.floor(page.info.width / P);
      const rows = Math.floor(page.info.height / P);
      if (bmp.width !== cols || bmp.height !== rows) {
        throw new Error(`${name} is ${bmp.width}x${bmp.height}; page ${i} needs ${cols}x${rows} (one texel per patch)`);
      }
      const tex = new THREE.Texture(bmp as unknown as HTMLImageElement);
      Object.assign(tex, { flipY: false, premultiplyAlpha: false, colorSpace: THREE.NoColorSpace, generateMipmaps: false,
        magFilter: THREE.NearestFilter, minFilter: THREE.NearestFilter, needsUpdate: true });
      if (page.info.sky) return; // no photo measured the sky: nothing to show there
      const mesh = this.viewer.pageMeshes[i];
      const feat0 = (mesh.material as THREE.RawShaderMaterial).uniforms.feat0;
      const mat = new THREE.RawShaderMaterial({
        glslVersion: THREE.GLSL3, vertexShader: GBUFFER_VERT, fragmentShader: EVIDENCE_FRAG,
        uniforms: { feat0, evid: { value: tex }, pageSize: { value: new THREE.Vector2(page.info.width, page.info.height) },
          evSize: { value: new THREE.Vector2(cols, rows) }, ...this.viewer.clipUniforms },
        side: THREE.DoubleSide, depthFunc: THREE.LessDepth, blending: THREE.NoBlending,
      });
      this.scene.add(new THREE.Mesh(mesh.geometry, mat));
    }));
  }

  /**
   * The weakly seen regions as the bake listed them (`weak_regions.json` beside the asset, biggest
   * first), the first `max`. Throws, with what to do, without a list or with another asset's.
   */
  async weakRegions(max = 8): Promise<WeakRegion[]> {
    const asset = this.viewer.asset;
    if (!asset) throw new Error('no asset is open');
    const res = await fetch(`${asset.base}weak_regions.json`);
    if (res.status === 404) throw new Error(NO_WEAK_LIST);
    if (!res.ok) throw new Error(`weak_regions.json: ${res.status} ${res.statusText}`);
    return checkRegionList(await res.json(), asset.manifest as unknown as Record<string, unknown>).slice(0, max);
  }

  /** Look at a weak region from its camera (one that sees it); the orbit then pivots on it. */
  flyTo(r: WeakRegion): void {
    const v = this.viewer;
    const centre = new THREE.Vector3(...r.centre);
    v.camera.position.fromArray(r.camera.position);
    if (r.camera.fov_y && r.camera.fov_y > 0 && r.camera.fov_y < 180) v.camera.fov = r.camera.fov_y;
    v.camera.updateProjectionMatrix();
    v.controls.target.copy(centre);
    v.camera.lookAt(new THREE.Vector3(...r.camera.look_at));
    v.camera.updateMatrixWorld(true);
  }

  /** Draw the evidence pass (before the resolve) when the overlay is on. */
  private pass(r: THREE.WebGLRenderer): void {
    if (!this.on) return;
    const buf = r.getDrawingBufferSize(new THREE.Vector2());
    if (!this.target) {
      this.target = new THREE.WebGLRenderTarget(buf.x, buf.y, { depthBuffer: true, minFilter: THREE.NearestFilter,
        magFilter: THREE.NearestFilter, generateMipmaps: false });
    } else if (this.target.width !== buf.x || this.target.height !== buf.y) this.target.setSize(buf.x, buf.y);
    r.setRenderTarget(this.target);
    r.setClearColor(0x000000, 0);
    r.clear(true, true, false);
    r.render(this.scene, this.viewer.viewCamera);
    this.viewer.shadeUniforms.ev.value = this.target.texture;
  }

  /** The evidence under CSS pixel (x, y) of the canvas (overlay on), or null off the model. */
  readAt(x: number, y: number): EvidenceTexel | null {
    if (!this.on || !this.target) return null;
    this.viewer.renderFrame();
    const rect = this.viewer.canvas.getBoundingClientRect();
    const t = this.target;
    const px = new Uint8Array(4);
    this.viewer.renderer.readRenderTargetPixels(t, Math.min(t.width - 1, Math.floor((x / rect.width) * t.width)),
      Math.min(t.height - 1, Math.floor((1 - y / rect.height) * t.height)), 1, 1, px);
    if (px[3] === 0) return null; // A > 0: a used slot
    return { views: px[0], pxPerUnit: (px[1] * 256 + px[2]) / 4 };
  }
}

/** "7 views · 12.3 px/cm" (or px/unit when unscaled). */
export function evidenceText(e: EvidenceTexel, scale: ScaleInfo): string {
  const views = `${e.views >= 255 ? '255+' : e.views} view${e.views === 1 ? '' : 's'}`;
  if (scale.metres_per_unit === null) return `${views} · ${e.pxPerUnit.toFixed(1)} px/unit`;
  return `${views} · ${(e.pxPerUnit / scale.metres_per_unit / 100).toFixed(2)} px/cm`; // px/unit over m/unit: px per metre
}

/** The legend and on/off switch (disabled, with the reason, without an evidence map). */
export class EvidencePanel {
  readonly root: HTMLElement;
  readonly readout: HTMLElement;

  constructor(parent: HTMLElement, viewer: Viewer, readonly overlay: EvidenceOverlay, public scale: ScaleInfo) {
    const box = document.createElement('input');
    box.type = 'checkbox';
    box.className = 'hv-evidence-toggle';
    box.disabled = !overlay.available;
    const label = document.createElement('label');
    label.className = 'hv-row';
    label.title = overlay.available ? 'tint the parts few training photos saw' : NO_EVIDENCE;
    label.append(box, ' Evidence map');
    this.readout = document.createElement('div');
    this.readout.className = 'hv-evidence-readout';
    this.readout.setAttribute('role', 'status');
    const legend = document.createElement('div');
    legend.className = 'hv-legend';
    legend.innerHTML = '<span class="hv-sw hv-red"></span> &lt; 2 views <span class="hv-sw hv-yellow"></span> 2–4 views'
      + ' <span class="hv-sw"></span> 5 or more';
    this.root = document.createElement('div');
    this.root.className = 'hv-overlay hv-panel hv-evidence';
    const list = document.createElement('ol');
    list.className = 'hv-weak-list';
    const find = document.createElement('button');
    find.className = 'hv-weak-find';
    find.textContent = 'Weakly seen regions';
    find.disabled = !overlay.available;
    find.addEventListener('click', () => {
      overlay.weakRegions().then((regions) => {
        list.replaceChildren(...regions.map((r, i) => {
          const li = document.createElement('li');
          const go = document.createElement('button');
          go.textContent = 'Fly to';
          go.setAttribute('aria-label', `Fly to weak region ${i + 1}`);
          go.addEventListener('click', () => overlay.flyTo(r));
          li.append(`${r.quads} quad${r.quads === 1 ? '' : 's'}, ${r.views.toFixed(1)} views `, go);
          if (r.advice) li.append(Object.assign(document.createElement('div'), { className: 'hv-weak-advice', textContent: r.advice }));
          return li;
        }));
        if (!regions.length) list.replaceChildren(Object.assign(document.createElement('li'), { textContent: 'none: every part was seen by 2 photos or more' }));
      }).catch((e) => { this.readout.textContent = (e as Error).message; });
    });
    this.root.append(label, legend, this.readout, find, list);
    if (!overlay.available) this.readout.textContent = NO_EVIDENCE;
    parent.appendChild(this.root);
    overlay.onChange.push((on) => { box.checked = on; });
    box.addEventListener('change', () => {
      overlay.setOn(box.checked).catch((e) => { box.checked = false; this.readout.textContent = (e as Error).message; });
    });
    viewer.canvas.addEventListener('pointermove', (e) => {
      if (!overlay.on) return;
      const r = viewer.canvas.getBoundingClientRect();
      const t = overlay.readAt(e.clientX - r.left, e.clientY - r.top);
      this.readout.textContent = t ? evidenceText(t, this.scale) : '';
    });
  }
}
