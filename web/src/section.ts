/**
 * Inspecting the shape: a section plane (and a thin slab of two planes) that hides what is in
 * front, orthographic front / side / top views with a scale bar and a PNG export at a known scale,
 * and the "surface" shading mode's raking light (shaders.ts: normals from the G-buffer's positions).
 *
 * The section is an axis-aligned plane (x, y or z, optionally flipped) at an offset given as a
 * fraction of the asset's bounding sphere, or any normal + offset through `setSection`. Fragments
 * on the side the normal points to are discarded in the G-buffer pass (shaders.ts, CLIP_GLSL), so
 * they are neither drawn nor picked.
 *
 * The views are true orthographic projections (ortho.ts: a three.js OrthographicCamera on the
 * perspective camera's axis), so the scale bar holds at every depth.
 */

import * as THREE from 'three';

import { download } from './player';
import { orthoSnapshot } from './snapshot';
import { formatBar, type ScaleInfo } from './units';
import type { OrbitLimits } from './views';
import type { Viewer } from './viewer';

export type SectionMode = 'off' | 'plane' | 'slab';
export type OrthoView = 'front' | 'side' | 'top';

export interface SectionSpec {
  mode: SectionMode;
  /** Unit normal of the plane (what lies on its side is hidden). */
  normal: [number, number, number];
  /** dot(normal, P) = offset on the plane (world units). */
  offset: number;
  /** Slab thickness (world units): kept is offset - thickness <= dot(n, P) <= offset. */
  thickness: number;
}

const AXES: Record<string, [number, number, number]> = { x: [1, 0, 0], y: [0, 1, 0], z: [0, 0, 1] };

function el<K extends keyof HTMLElementTagNameMap>(tag: K, attrs: Record<string, string> = {}, ...kids: Array<Node | string>) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  e.append(...kids);
  return e;
}

/** Set the section of `viewer` (clip uniforms of every page material). */
export function setSection(viewer: Viewer, s: SectionSpec): void {
  const n = new THREE.Vector3(...s.normal);
  if (!(n.length() > 0)) throw new Error('section normal must be non-zero');
  n.normalize();
  const u = viewer.clipUniforms;
  u.clipMode.value = s.mode === 'off' ? 0 : s.mode === 'plane' ? 1 : 2;
  u.clipPlane.value.set(n.x, n.y, n.z, s.offset);
  u.clipSlab.value = Math.max(0, s.thickness);
}

/** The section `viewer` draws now (read back from its clip uniforms). */
export function currentSection(viewer: Viewer): SectionSpec {
  const u = viewer.clipUniforms;
  const p = u.clipPlane.value;
  const mode: SectionMode = u.clipMode.value === 0 ? 'off' : u.clipMode.value === 1 ? 'plane' : 'slab';
  return { mode, normal: [p.x, p.y, p.z], offset: p.w, thickness: u.clipSlab.value };
}

/** The light of surface mode from azimuth and elevation (degrees, world +z up). */
export function setLight(viewer: Viewer, azimuth: number, elevation: number): THREE.Vector3 {
  const a = THREE.MathUtils.degToRad(azimuth);
  const e = THREE.MathUtils.degToRad(elevation);
  return viewer.shadeUniforms.light.value.set(Math.cos(e) * Math.cos(a), Math.cos(e) * Math.sin(a), Math.sin(e)).normalize();
}

/** Look at the whole asset along an axis, orthographically (front: along +y, side: along -x,
 *  top: down -z, image up +y); the view is 2.2 radii high. */
export function orthoView(viewer: Viewer, view: OrthoView): void {
  const [centre, radius] = viewer.bounds();
  const dir = { front: new THREE.Vector3(0, 1, 0), side: new THREE.Vector3(-1, 0, 0), top: new THREE.Vector3(0, 0, -1) }[view];
  const up = view === 'top' ? new THREE.Vector3(0, 1, 0) : new THREE.Vector3(0, 0, 1);
  const cam = viewer.camera;
  // the perspective pose the orthographic camera follows: its depth to the target sets the scale
  const d = (1.1 * radius) / Math.tan(THREE.MathUtils.degToRad(cam.fov / 2));
  viewer.setOrbitLimits(null);
  cam.position.copy(centre).addScaledVector(dir, -d);
  cam.up.copy(up);
  cam.lookAt(centre);
  cam.updateProjectionMatrix();
  viewer.controls.target.copy(centre);
  viewer.controls.update();
  viewer.setOrthographic(true);
}

/** CSS pixels per world unit: exact at every depth in an orthographic view; in perspective, at
 *  the orbit target's depth. */
export function pixelsPerUnit(viewer: Viewer): number {
  const half = viewer.orthoHalfHeight();
  if (half !== null) return viewer.canvas.clientHeight / (2 * half);
  const cam = viewer.camera;
  const fwd = new THREE.Vector3(0, 0, -1).applyQuaternion(cam.quaternion);
  const depth = Math.max(viewer.controls.target.clone().sub(cam.position).dot(fwd), 1e-9);
  return viewer.canvas.clientHeight / (2 * depth * Math.tan(THREE.MathUtils.degToRad(cam.fov / 2)));
}

/** A round bar length (1, 2 or 5 x 10^k metres, or units when unscaled) about `px` pixels long. */
export function barLength(pxPerUnit: number, scale: ScaleInfo, px = 120): number {
  const mpu = scale.metres_per_unit ?? 1;
  const want = (px / pxPerUnit) * mpu; // metres (or units)
  const k = Math.pow(10, Math.floor(Math.log10(want)));
  const step = [1, 2, 5, 10].find((f) => f * k >= want * 0.7) ?? 10;
  return (step * k) / mpu;
}

/** The panel: section mode, axis, offset and thickness; the views; the surface light. */
export class SectionPanel {
  readonly root: HTMLElement;
  spec: SectionSpec = { mode: 'off', normal: [0, 0, 1], offset: 0, thickness: 0.1 };
  ortho: OrthoView | null = null;
  private readonly bar: HTMLElement;
  private readonly exportButton: HTMLButtonElement;
  private readonly status: HTMLElement;
  private saved: { fov: number; up: THREE.Vector3; limits: OrbitLimits } | null = null;

  /** `parent`: the viewer's box (the scale bar goes there); `panelParent`: where the panel goes. */
  constructor(parent: HTMLElement, private readonly viewer: Viewer, public scale: ScaleInfo, panelParent: HTMLElement = parent) {
    const [centre, radius] = viewer.bounds();
    const mode = el('select', { 'aria-label': 'section', class: 'hv-section-mode' },
      el('option', { value: 'off' }, 'no section'), el('option', { value: 'plane' }, 'section plane'),
      el('option', { value: 'slab' }, 'thin slab'));
    const axis = el('select', { 'aria-label': 'section axis', class: 'hv-section-axis' },
      ...['x', 'y', 'z', '-x', '-y', '-z'].map((a) => el('option', { value: a }, `normal ${a}`)));
    axis.value = 'z';
    const offset = el('input', { type: 'range', min: '-1', max: '1', step: '0.005', value: '0', 'aria-label': 'section offset', class: 'hv-section-offset' });
    const thick = el('input', { type: 'range', min: '0.005', max: '0.5', step: '0.005', value: '0.05', 'aria-label': 'slab thickness', class: 'hv-section-thickness' });
    const apply = () => {
      const a = axis.value.replace('-', '');
      const sign = axis.value.startsWith('-') ? -1 : 1;
      const n = AXES[a].map((v) => v * sign) as [number, number, number];
      const c = n[0] * centre.x + n[1] * centre.y + n[2] * centre.z;
      this.spec = { mode: mode.value as SectionMode, normal: n, offset: c + Number(offset.value) * radius, thickness: Number(thick.value) * radius };
      setSection(viewer, this.spec);
    };
    for (const c of [mode, axis, offset, thick]) c.addEventListener('input', apply);
    const views = el('div', { class: 'hv-row' }, ...(['front', 'side', 'top'] as OrthoView[]).map((v) => {
      const b = el('button', { class: `hv-ortho-${v}` }, v);
      b.addEventListener('click', () => this.setOrtho(v));
      return b;
    }));
    const persp = el('button', { class: 'hv-ortho-off' }, 'perspective');
    persp.addEventListener('click', () => this.setOrtho(null));
    views.appendChild(persp);
    this.exportButton = el('button', { class: 'hv-ortho-export', title: 'the orthographic view as a PNG, its px per metre in the name and the PNG' }, 'Export PNG');
    this.exportButton.disabled = true;
    this.exportButton.addEventListener('click', () => this.exportPng());
    this.status = el('div', { class: 'hv-section-status', role: 'status' });
    const az = el('input', { type: 'range', min: '0', max: '360', step: '1', value: '315', 'aria-label': 'light azimuth', class: 'hv-light-az' });
    const elev = el('input', { type: 'range', min: '0', max: '90', step: '1', value: '20', 'aria-label': 'light elevation', class: 'hv-light-el' });
    const light = () => setLight(viewer, Number(az.value), Number(elev.value));
    az.addEventListener('input', light);
    elev.addEventListener('input', light);
    light();
    const smooth = el('input', { type: 'range', min: '1', max: '8', step: '1', value: '2', 'aria-label': 'normal smoothing', class: 'hv-normal-step' });
    smooth.addEventListener('input', () => { viewer.shadeUniforms.normalStep.value = Number(smooth.value); });
    const surface = el('input', { type: 'checkbox', class: 'hv-surface', 'aria-label': 'surface shading' }) as HTMLInputElement;
    surface.addEventListener('change', () => viewer.setOutput(surface.checked ? 'surface' : 'rgb'));
    this.bar = el('div', { class: 'hv-overlay hv-scalebar hv-hidden' }, el('div', { class: 'hv-scalebar-bar' }), el('span', {}, ''));
    parent.appendChild(this.bar);
    this.root = el('div', { class: 'hv-overlay hv-panel hv-section' },
      el('div', { class: 'hv-title' }, 'Section and views'),
      el('div', { class: 'hv-row' }, mode, axis), el('label', { class: 'hv-row' }, 'offset ', offset),
      el('label', { class: 'hv-row' }, 'slab ', thick), views,
      el('div', { class: 'hv-row' }, this.exportButton), this.status,
      el('label', { class: 'hv-row' }, surface, ' surface shading (raking light)'),
      el('label', { class: 'hv-row' }, 'light ↻ ', az), el('label', { class: 'hv-row' }, 'light ↑ ', elev),
      el('label', { class: 'hv-row', title: 'pixels between the depth samples of a normal: more smooths the facets of the quads' }, 'smooth ', smooth));
    panelParent.appendChild(this.root);
    viewer.afterFrame.push(() => this.drawBar());
  }

  /** Switch to an axis view (null: back to perspective at the previous field of view). */
  setOrtho(v: OrthoView | null): void {
    const cam = this.viewer.camera;
    if (v && !this.saved) this.saved = { fov: cam.fov, up: cam.up.clone(), limits: this.viewer.orbitLimits() };
    this.ortho = v;
    this.exportButton.disabled = v === null;
    this.status.textContent = '';
    if (v) {
      orthoView(this.viewer, v);
      return;
    }
    this.viewer.setOrthographic(false);
    if (!this.saved) return;
    const [centre, radius] = this.viewer.bounds();
    const dir = cam.position.clone().sub(centre).normalize();
    cam.up.copy(this.saved.up);
    cam.fov = this.saved.fov;
    cam.position.copy(centre).addScaledVector(dir, (1.1 * radius) / Math.sin(THREE.MathUtils.degToRad(cam.fov / 2)));
    cam.lookAt(centre);
    cam.updateProjectionMatrix();
    this.viewer.controls.update();
    this.viewer.setOrbitLimits(this.saved.limits);
    this.saved = null;
  }

  /** Download the orthographic view as a PNG (snapshot.ts); a refusal is said in the panel. */
  exportPng(size?: { width: number; height: number }): ReturnType<typeof orthoSnapshot> | null {
    try {
      const snap = orthoSnapshot(this.viewer, this.scale, this.ortho ?? 'view', size);
      download(snap.blob, snap.name);
      this.status.textContent = `exported ${snap.name} (${snap.width} × ${snap.height} px)`;
      return snap;
    } catch (e) {
      this.status.textContent = (e as Error).message;
      return null;
    }
  }

  private drawBar(): void {
    this.bar.classList.toggle('hv-hidden', this.ortho === null);
    if (this.ortho === null) return;
    const ppu = pixelsPerUnit(this.viewer);
    const len = barLength(ppu, this.scale);
    (this.bar.firstChild as HTMLElement).style.width = `${(len * ppu).toFixed(1)}px`;
    (this.bar.lastChild as HTMLElement).textContent = formatBar(len, this.scale);
  }
}
