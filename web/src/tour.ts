/**
 * Guided tours (docs/publish.md): an ordered list of steps, each a saved camera with a title,
 * Markdown text, an optional image and language, and what it shows (a measurement, a section, an
 * overlay: tour-state.ts). `TourPlayer` moves the viewer's camera smoothly from step to step
 * (position lerp, orientation slerp, fov lerp, eased), lands exactly on the saved camera and shows
 * the step's state through its host; `TourPanel` shows the step's text with previous / play / next. The panel is not a
 * `hv-overlay`, so it stays with `?ui=0` (the web export's page and the oEmbed iframe).
 */

import * as THREE from 'three';

import type { StepState, StepStateHost } from './tour-state';
import type { CameraSpec, Viewer } from './viewer';

export interface TourStep {
  title: string;
  text: string;
  camera: CameraSpec;
  image?: string | null;
  lang?: string | null;
  /** What the step shows besides its camera (tour-state.ts); null: the view is left as it is. */
  state?: StepState | null;
}

export interface Tour {
  id?: string;
  title: string;
  lang: string;
  steps: TourStep[];
}

const ease = (t: number) => (t < 0.5 ? 2 * t * t : 1 - (-2 * t + 2) ** 2 / 2);

function decompose(c: CameraSpec): { p: THREE.Vector3; q: THREE.Quaternion } {
  const p = new THREE.Vector3();
  const q = new THREE.Quaternion();
  new THREE.Matrix4().fromArray(c.c2w).decompose(p, q, new THREE.Vector3());
  return { p, q };
}

/** Plays a tour on a viewer: `goto(i)` flies to step i; `play()` visits every step in turn. */
export class TourPlayer {
  tour: Tour | null = null;
  index = -1;
  playing = false;
  moveMs = 1200;
  dwellMs = 2500;
  private token = 0;
  onStep: ((i: number) => void) | null = null;
  /** What the current step's state could not show (for the panel). */
  notes: string[] = [];

  /** `host`: applies each step's measurement, section and overlay (null: the camera only). */
  constructor(private viewer: Viewer, public host: StepStateHost | null = null) {}

  setTour(t: Tour | null): void {
    this.stop();
    this.tour = t;
    this.index = -1;
  }

  /** Fly to step `i` (clamped); resolves when the camera is on the saved one exactly. */
  async goto(i: number, ms = this.moveMs): Promise<void> {
    if (!this.tour || !this.tour.steps.length) return;
    i = Math.max(0, Math.min(this.tour.steps.length - 1, i));
    const token = ++this.token;
    const to = this.tour.steps[i].camera;
    const from = this.viewer.getCamera();
    this.index = i;
    this.notes = [];
    // the section, overlay and measurement show from the start of the move (the overlay may load)
    const applied = this.host ? this.host.apply(this.tour.steps[i].state) : Promise.resolve([]);
    this.onStep?.(i);
    const a = decompose(from);
    const b = decompose(to);
    const t0 = performance.now();
    await new Promise<void>((resolve) => {
      const frame = () => {
        if (token !== this.token) return resolve();
        const k = ms > 0 ? Math.min(1, (performance.now() - t0) / ms) : 1;
        if (k >= 1) {
          this.viewer.setCamera(to); // land on the saved camera, not a float away from it
          return resolve();
        }
        const e = ease(k);
        const m = new THREE.Matrix4().compose(a.p.clone().lerp(b.p, e), a.q.clone().slerp(b.q, e),
          new THREE.Vector3(1, 1, 1));
        this.viewer.setCamera({ c2w: m.toArray(), fovY: from.fovY + (to.fovY - from.fovY) * e });
        requestAnimationFrame(frame);
      };
      requestAnimationFrame(frame);
    });
    const notes = await applied;
    if (token === this.token) {
      this.notes = notes;
      if (notes.length) this.onStep?.(i);
    }
  }

  next(): Promise<void> { return this.goto(this.index + 1); }
  prev(): Promise<void> { return this.goto(this.index - 1); }

  /** Visit every step from the first (or the current one), pausing `dwellMs` on each. */
  async play(): Promise<void> {
    if (!this.tour) return;
    this.playing = true;
    for (let i = Math.max(0, this.index === this.tour.steps.length - 1 ? 0 : this.index); i < this.tour.steps.length; i++) {
      await this.goto(i);
      if (!this.playing) return; // stopped, or moved by hand
      if (i < this.tour.steps.length - 1) await new Promise((r) => setTimeout(r, this.dwellMs));
      if (!this.playing) return;
    }
    this.playing = false;
  }

  stop(): void {
    this.playing = false;
    this.token++;
  }
}

function escape(s: string): string {
  return s.replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' })[c]!);
}

/** A small, safe Markdown subset: paragraphs, line breaks, **bold**, *italic*, `code`, [links](http…).
 * Everything is escaped first, so the text can never inject markup. */
export function markdown(src: string): string {
  return escape(src).split(/\n{2,}/).map((para) => '<p>' + para
    .replace(/\*\*(.+?)\*\*/g, '<strong>$1</strong>')
    .replace(/\*(.+?)\*/g, '<em>$1</em>')
    .replace(/`(.+?)`/g, '<code>$1</code>')
    .replace(/\[([^\]]+)\]\((https?:\/\/[^)\s]+)\)/g, '<a href="$2" target="_blank" rel="noopener">$1</a>')
    .replace(/\n/g, '<br>') + '</p>').join('');
}

const PANEL_STYLE = 'position:absolute;left:12px;bottom:12px;max-width:min(420px,70%);background:rgba(20,20,24,.85);'
  + 'color:#eee;font:14px/1.4 system-ui,sans-serif;padding:10px 12px;border-radius:6px;z-index:5';

/** The tour's text and controls over the viewer. */
export class TourPanel {
  readonly root: HTMLElement;
  private body: HTMLElement;
  private counter: HTMLElement;

  constructor(parent: HTMLElement, private player: TourPlayer) {
    this.root = document.createElement('div');
    this.root.className = 'hv-tour';
    this.root.setAttribute('style', PANEL_STYLE);
    this.root.setAttribute('role', 'region');
    this.root.setAttribute('aria-label', 'Guided tour');
    this.body = document.createElement('div');
    this.body.className = 'hv-tour-body';
    this.counter = document.createElement('span');
    this.counter.className = 'hv-tour-counter';
    const bar = document.createElement('div');
    bar.setAttribute('style', 'display:flex;gap:6px;align-items:center;margin-top:6px');
    const button = (label: string, cls: string, fn: () => void) => {
      const b = document.createElement('button');
      b.type = 'button';
      b.textContent = label;
      b.className = cls;
      b.addEventListener('click', fn);
      bar.appendChild(b);
    };
    button('◀ Previous', 'hv-tour-prev', () => { player.stop(); void player.prev(); });
    button('▶ Play', 'hv-tour-play', () => { if (player.playing) player.stop(); else void player.play(); });
    button('Next ▶', 'hv-tour-next', () => { player.stop(); void player.next(); });
    bar.appendChild(this.counter);
    this.root.append(this.body, bar);
    parent.appendChild(this.root);
    player.onStep = () => this.show();
    this.show();
  }

  show(): void {
    const t = this.player.tour;
    if (!t) { this.root.hidden = true; return; }
    this.root.hidden = false;
    const i = this.player.index;
    const s = i >= 0 ? t.steps[i] : null;
    this.root.lang = (s?.lang || t.lang) ?? '';
    this.body.innerHTML = s
      ? `<strong class="hv-tour-title">${escape(s.title)}</strong>${markdown(s.text || '')}`
        + (s.image && /^(https?:\/\/|[^:]*$)/.test(s.image) ? `<img src="${escape(s.image)}" alt="" style="max-width:100%">` : '')
      : `<strong class="hv-tour-title">${escape(t.title)}</strong><p>${t.steps.length} steps: press Play.</p>`;
    this.counter.textContent = s ? `${i + 1} / ${t.steps.length}` : '';
    if (s && this.player.notes.length) {
      const note = document.createElement('p');
      note.className = 'hv-tour-note';
      note.textContent = this.player.notes.join(' ');
      this.body.appendChild(note);
    }
  }
}

/** Fetch a tours.json (a list of tours); [] when there is none. */
export async function loadTours(url: string): Promise<Tour[]> {
  const res = await fetch(url);
  if (!res.ok) return [];
  const data = await res.json();
  return Array.isArray(data) ? (data as Tour[]) : [];
}
