/**
 * The measuring tool: point-to-point distance, a polyline (total length), height above a ground
 * plane (three picked points, or one point and the scene's up +z), and the angle at a vertex.
 * Points are picked on the surface (pick.ts); readouts use the asset's scale (units.ts). A click
 * on empty sky adds nothing and says so. The points and lines are drawn in an SVG layer over the
 * canvas, re-projected after every frame.
 *
 * Embedders (the web app) pass `onMeasure` to save finished measurements; the stand-alone page
 * only shows them.
 */

import * as THREE from 'three';

import { pickSurface, type Vec3 } from './pick';
import { angleAt, distance, formatLength, heightAbove, planeFrom3, polylineLength, type Plane, type ScaleInfo } from './units';
import type { Viewer } from './viewer';

export type MeasureKind = 'distance' | 'polyline' | 'height' | 'angle';
export const MEASURE_KINDS: MeasureKind[] = ['distance', 'polyline', 'height', 'angle'];
export type GroundMode = 'up' | 'three';

/** A finished measurement, as the server stores it (server/routes_measure.py). */
export interface MeasureResult {
  kind: MeasureKind;
  points: Vec3[];
  plane: Plane | null;
  /** Scene units, or degrees for an angle. */
  value: number;
  text: string;
  /** The saved measurement's id when it was shown from the saved ones (`show`); a tour step refers to it. */
  id?: string;
}

export const SKY_MESSAGE = 'No surface under the cursor (empty sky): click on the model itself. No point was added.';

const SVG = 'http://www.w3.org/2000/svg';

function el<K extends keyof HTMLElementTagNameMap>(tag: K, attrs: Record<string, string> = {}, ...kids: Array<Node | string>) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  e.append(...kids);
  return e;
}

export class MeasureTool {
  readonly root: HTMLElement;
  kind: MeasureKind = 'distance';
  ground: GroundMode = 'up';
  /** Points of the measurement in progress (for height: the ground points first). */
  points: Vec3[] = [];
  /** The last finished measurement. */
  result: MeasureResult | null = null;
  /** The last message shown (a refusal or a hint). */
  message = '';
  active = false;
  readonly onMeasure: Array<(r: MeasureResult) => void> = [];

  private readonly svg: SVGSVGElement;
  private readonly readout: HTMLElement;
  private readonly status: HTMLElement;
  private readonly toggle: HTMLButtonElement;
  private readonly finish: HTMLButtonElement;
  private readonly groundSel: HTMLSelectElement;
  private down: { x: number; y: number } | null = null;

  /** `parent`: the viewer's box (the drawing layer goes there); `panelParent`: where the panel
   *  goes (default the same, as an overlay; the web app puts it in its side bar). */
  constructor(parent: HTMLElement, private readonly viewer: Viewer, public scale: ScaleInfo, panelParent: HTMLElement = parent) {
    this.svg = document.createElementNS(SVG, 'svg');
    this.svg.setAttribute('class', 'hv-measure-layer');
    parent.appendChild(this.svg);
    const kindSel = el('select', { 'aria-label': 'what to measure', class: 'hv-measure-kind' },
      ...MEASURE_KINDS.map((k) => el('option', { value: k }, k === 'height' ? 'height above ground' : k === 'angle' ? 'angle at a vertex' : k)));
    kindSel.addEventListener('change', () => this.setKind(kindSel.value as MeasureKind));
    this.groundSel = el('select', { 'aria-label': 'ground plane', class: 'hv-measure-ground hv-hidden' },
      el('option', { value: 'up' }, 'ground: 1 point + up (+z)'), el('option', { value: 'three' }, 'ground: 3 points'));
    this.groundSel.addEventListener('change', () => { this.ground = this.groundSel.value as GroundMode; this.clear(); });
    this.toggle = el('button', { class: 'hv-measure-toggle', 'aria-pressed': 'false' }, 'Measure') as HTMLButtonElement;
    this.toggle.addEventListener('click', () => this.setActive(!this.active));
    this.finish = el('button', { class: 'hv-measure-finish hv-hidden' }, 'Finish line') as HTMLButtonElement;
    this.finish.addEventListener('click', () => this.finishPolyline());
    const clear = el('button', { class: 'hv-measure-clear' }, 'Clear');
    clear.addEventListener('click', () => { this.clear(); this.result = null; this.readout.textContent = ''; });
    this.readout = el('div', { class: 'hv-measure-readout', role: 'status' });
    this.status = el('div', { class: 'hv-measure-status', role: 'status' });
    this.root = el('div', { class: 'hv-overlay hv-panel hv-measure' },
      el('div', { class: 'hv-title' }, 'Measure'),
      el('div', { class: 'hv-row' }, this.toggle, kindSel), this.groundSel,
      el('div', { class: 'hv-row' }, this.finish, clear), this.readout, this.status);
    panelParent.appendChild(this.root);
    viewer.canvas.addEventListener('pointerdown', (e) => { this.down = { x: e.clientX, y: e.clientY }; });
    viewer.canvas.addEventListener('pointerup', (e) => this.onUp(e));
    viewer.afterFrame.push(() => this.draw());
    this.setScale(scale);
  }

  setScale(scale: ScaleInfo): void {
    this.scale = scale;
    if (this.result) {
      this.result.text = this.text(this.result.kind, this.result.value);
      this.readout.textContent = `${this.result.kind}: ${this.result.text}`;
    }
  }

  setActive(on: boolean): void {
    this.active = on;
    this.toggle.setAttribute('aria-pressed', String(on));
    this.toggle.textContent = on ? 'Stop measuring' : 'Measure';
    this.viewer.canvas.style.cursor = on ? 'crosshair' : '';
    this.say(on ? this.hint() : '');
  }

  setKind(kind: MeasureKind): void {
    this.kind = kind;
    this.groundSel.classList.toggle('hv-hidden', kind !== 'height');
    this.finish.classList.toggle('hv-hidden', kind !== 'polyline');
    this.clear();
  }

  clear(): void {
    this.points = [];
    if (this.active) this.say(this.hint());
  }

  /** A click at CSS pixel (x, y) of the canvas: pick and add the point (what a click does). */
  clickAt(x: number, y: number): Vec3 | null {
    const hit = pickSurface(this.viewer, x, y);
    if (!hit) {
      this.say(SKY_MESSAGE);
      return null;
    }
    this.addPoint(hit.point);
    return hit.point;
  }

  /** Add a picked point; finishes the measurement when it has all its points. */
  addPoint(p: Vec3): void {
    if (this.result && this.points.length === 0) this.result = null;
    this.points.push(p);
    const n = this.points.length;
    const groundN = this.ground === 'three' ? 3 : 1;
    if (this.kind === 'distance' && n === 2) this.complete(distance(this.points[0], this.points[1]), null);
    else if (this.kind === 'angle' && n === 3) this.complete(angleAt(this.points[0], this.points[1], this.points[2]), null);
    else if (this.kind === 'height' && n === groundN + 1) {
      const plane = this.ground === 'three' ? planeFrom3(this.points[0], this.points[1], this.points[2])
        : { point: this.points[0], normal: [0, 0, 1] as Vec3 };
      if (!plane) {
        this.points = [];
        this.say('The three ground points are on one line: pick three points that span the ground.');
        return;
      }
      this.complete(heightAbove(plane, this.points[n - 1]), plane);
    } else {
      if (this.kind === 'polyline' && n >= 2) this.readout.textContent = `length ${this.text('polyline', polylineLength(this.points))} (${n} points)`;
      this.say(this.hint());
    }
  }

  /** Draw a (saved) measurement on the model and show its readout. */
  show(m: { kind: MeasureKind; points: Vec3[]; plane: Plane | null; value: number; id?: string }): void {
    this.points = [];
    if (m.kind === 'height') this.ground = m.points.length === 4 ? 'three' : 'up';
    this.result = { kind: m.kind, points: m.points, plane: m.plane, value: m.value, id: m.id, text: this.text(m.kind, m.value) };
    this.readout.textContent = `${m.kind}: ${this.result.text}`;
  }

  finishPolyline(): void {
    if (this.kind !== 'polyline' || this.points.length < 2) {
      this.say('A line needs two points or more: click on the model.');
      return;
    }
    this.complete(polylineLength(this.points), null);
  }

  private complete(value: number, plane: Plane | null): void {
    if (!Number.isFinite(value)) {
      this.points = [];
      this.say('Two of the points are the same point: pick points some distance apart.');
      return;
    }
    const r: MeasureResult = { kind: this.kind, points: this.points.slice(), plane, value, text: this.text(this.kind, value) };
    this.result = r;
    this.points = [];
    this.readout.textContent = `${r.kind}: ${r.text}`;
    this.say('Done. Click again to start a new measurement.');
    for (const f of this.onMeasure) f(r);
  }

  text(kind: MeasureKind, value: number): string {
    return kind === 'angle' ? `${value.toFixed(1)}°` : formatLength(value, this.scale);
  }

  private hint(): string {
    const n = this.points.length;
    if (this.kind === 'height') {
      const g = this.ground === 'three' ? 3 : 1;
      return n < g ? `Click ground point ${n + 1} of ${g}.` : 'Click the point whose height to measure.';
    }
    if (this.kind === 'angle') return ['Click the first end.', 'Click the vertex.', 'Click the other end.'][n] ?? '';
    if (this.kind === 'polyline') return n < 2 ? 'Click the points of the line.' : 'Click more points, or "Finish line".';
    return n === 0 ? 'Click the first point.' : 'Click the second point.';
  }

  private say(text: string): void {
    this.message = text;
    this.status.textContent = text;
  }

  private onUp(e: PointerEvent): void {
    const d = this.down;
    this.down = null;
    if (!this.active || e.button !== 0 || !d || Math.hypot(e.clientX - d.x, e.clientY - d.y) > 4) return; // a drag orbits
    const r = this.viewer.canvas.getBoundingClientRect();
    this.clickAt(e.clientX - r.left, e.clientY - r.top);
  }

  /** Re-project the points and lines of the current (or last) measurement over the canvas. */
  private draw(): void {
    const pts = this.points.length ? this.points : this.result?.points ?? [];
    const w = this.viewer.canvas.clientWidth;
    const h = this.viewer.canvas.clientHeight;
    this.svg.setAttribute('viewBox', `0 0 ${w} ${h}`);
    const xy = pts.map((p) => {
      const v = new THREE.Vector3(...p).project(this.viewer.viewCamera);
      return [((v.x + 1) / 2) * w, ((1 - v.y) / 2) * h, v.z];
    });
    const kind = this.points.length ? this.kind : this.result?.kind;
    const ground = kind === 'height' ? (this.ground === 'three' ? 3 : 1) : 0;
    let s = '';
    const line = kind === 'height' ? xy.slice(ground - 1) : xy;
    if (line.length > 1 && line.every((q) => q[2] < 1)) {
      s += `<polyline points="${line.map((q) => `${q[0].toFixed(1)},${q[1].toFixed(1)}`).join(' ')}" />`;
    }
    xy.forEach((q, i) => {
      if (q[2] < 1) s += `<circle class="${i < ground ? 'g' : ''}" cx="${q[0].toFixed(1)}" cy="${q[1].toFixed(1)}" r="4" />`;
    });
    if (s !== this.svg.innerHTML) this.svg.innerHTML = s;
  }
}
