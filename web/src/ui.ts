/**
 * The overlays on top of the canvas: loading progress, errors, the fps read-out, view settings
 * and the camera-path editor (keyframes, duration, fps, play / pause, save / load, record).
 * `?ui=0` never builds them (except the error message, since there is nothing else to show then).
 */

import { CameraPath } from './camera-path';
import { download, recordPath, type PathPlayer } from './player';
import type { OutputMode, Viewer } from './viewer';

type Attrs = Record<string, string | number | boolean | ((e: Event) => void)>;

function el<K extends keyof HTMLElementTagNameMap>(tag: K, attrs: Attrs = {}, ...children: Array<Node | string>): HTMLElementTagNameMap[K] {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (typeof v === 'function') e.addEventListener(k.replace(/^on/, ''), v);
    else if (typeof v === 'boolean') { if (v) e.setAttribute(k, ''); }
    else e.setAttribute(k, String(v));
  }
  e.append(...children);
  return e;
}

function mb(bytes: number): string {
  return (bytes / 1e6).toFixed(1);
}

export class LoadingOverlay {
  private readonly root: HTMLElement;
  private readonly bar: HTMLElement;
  private readonly text: HTMLElement;

  constructor(parent: HTMLElement) {
    this.bar = el('div', { class: 'hv-bar-fill' });
    this.text = el('div', { class: 'hv-loading-text' }, 'Loading asset…');
    this.root = el('div', { class: 'hv-overlay hv-loading', role: 'status' }, this.text, el('div', { class: 'hv-bar' }, this.bar));
    parent.appendChild(this.root);
  }

  progress(loaded: number, total: number, what: string): void {
    const pct = total > 0 ? Math.min(100, (100 * loaded) / total) : 0;
    this.bar.style.width = `${pct.toFixed(1)}%`;
    this.text.textContent = `Loading asset… ${pct.toFixed(0)} % (${mb(loaded)} / ${mb(total)} MB, ${what})`;
  }

  close(): void {
    this.root.remove();
  }
}

/** A readable message in the middle of the page (a missing or malformed asset, no WebGL2). */
export function showError(parent: HTMLElement, title: string, message: string): void {
  parent.querySelector('.hv-error')?.remove();
  parent.appendChild(el('div', { class: 'hv-overlay hv-error', role: 'alert' },
    el('h1', {}, title), el('p', { class: 'hv-error-message' }, message)));
}

export class StatsOverlay {
  private readonly root: HTMLElement;
  private last = 0;

  constructor(parent: HTMLElement, private readonly viewer: Viewer) {
    this.root = el('div', { class: 'hv-overlay hv-stats' });
    parent.appendChild(this.root);
    viewer.afterFrame.push(() => this.update());
  }

  private update(): void {
    const now = performance.now();
    if (now - this.last < 250) return;
    this.last = now;
    const s = this.viewer.stats();
    this.root.textContent = `${s.fps.toFixed(1)} fps · ${s.triangles.toLocaleString()} triangles · ${s.drawCalls} draw calls · ${s.width}×${s.height}`;
  }
}

export class SettingsPanel {
  constructor(parent: HTMLElement, viewer: Viewer) {
    const output = el('select', {
      title: 'output',
      onchange: (e: Event) => viewer.setOutput((e.target as HTMLSelectElement).value as OutputMode),
    }, el('option', { value: 'rgb' }, 'RGB'), el('option', { value: 'depth' }, 'Depth'));
    output.value = viewer.output === 'depth' ? 'depth' : 'rgb';
    const scales = [0.25, 0.5, 0.75, 1, 1.5, 2];
    const scale = el('select', {
      title: 'resolution scale',
      onchange: (e: Event) => viewer.setResolutionScale(Number((e.target as HTMLSelectElement).value)),
    }, ...scales.map((s) => el('option', { value: s }, `${s}×`)));
    scale.value = String(viewer.resolutionScale);
    parent.appendChild(el('div', { class: 'hv-overlay hv-panel hv-settings' },
      el('label', {}, 'Output ', output),
      el('label', {}, 'Resolution ', scale),
      el('button', { onclick: () => (viewer.views.length ? viewer.goToView(0) : viewer.frameAll()),
        title: viewer.views.length ? 'back to the first photo\'s camera' : 'frame the whole asset' }, 'Reset view')));
  }
}

/**
 * The "views" menu: every camera of the capture (training views, then the held-out ones), with
 * previous / next buttons; choosing one jumps there (Viewer.goToView), where the orbit then pivots.
 */
export class ViewsPanel {
  readonly root: HTMLElement;
  private readonly select: HTMLSelectElement;

  constructor(parent: HTMLElement, private readonly viewer: Viewer) {
    this.select = el('select', {
      class: 'hv-views-select', 'aria-label': 'views of the capture',
      onchange: () => this.go(Number(this.select.value)),
    });
    const views = viewer.views;
    views.forEach((v, i) => {
      const what = v.split === 'train' ? 'photo' : 'held-out photo';
      this.select.appendChild(el('option', { value: i }, `${i + 1}. ${v.label ?? v.name} (${what})`));
    });
    this.root = el('div', { class: 'hv-overlay hv-panel hv-views' },
      el('div', { class: 'hv-title' }, `Views (${views.length})`),
      el('div', { class: 'hv-row' },
        el('button', { onclick: () => this.go(this.viewer.currentView - 1), title: 'previous camera', 'aria-label': 'previous view' }, '◀'),
        this.select,
        el('button', { onclick: () => this.go(this.viewer.currentView + 1), title: 'next camera', 'aria-label': 'next view' }, '▶')));
    parent.appendChild(this.root);
    viewer.onView.push((i) => { this.select.value = String(i); });
    this.select.value = String(Math.max(0, viewer.currentView));
  }

  private go(i: number): void {
    const n = this.viewer.views.length;
    if (!n) return;
    this.viewer.goToView(((i % n) + n) % n);
  }
}

export class PathPanel {
  private readonly list: HTMLOListElement;
  private readonly playBtn: HTMLButtonElement;
  private readonly recordBtn: HTMLButtonElement;
  private readonly slider: HTMLInputElement;
  private readonly duration: HTMLInputElement;
  private readonly fps: HTMLInputElement;
  private readonly status: HTMLElement;
  private selected = -1;

  constructor(parent: HTMLElement, private readonly viewer: Viewer, private readonly player: PathPlayer) {
    this.list = el('ol', { class: 'hv-keyframes' });
    this.playBtn = el('button', { onclick: () => this.togglePlay() }, 'Play');
    this.recordBtn = el('button', { onclick: () => void this.record(), title: 'play the path once and download a video' }, 'Record');
    this.slider = el('input', { type: 'range', min: 0, max: 1000, value: 0, title: 'time',
      oninput: () => { this.player.pause(); this.player.seek((Number(this.slider.value) / 1000) * this.path.duration); } });
    this.duration = el('input', { type: 'number', min: 0.1, step: 0.1, value: this.path.duration, title: 'duration (s)',
      onchange: () => this.edit(() => this.path.setDuration(Number(this.duration.value))) });
    this.fps = el('input', { type: 'number', min: 1, max: 120, step: 1, value: this.path.fps, title: 'frames per second',
      onchange: () => this.edit(() => this.path.setFps(Number(this.fps.value))) });
    const file = el('input', { type: 'file', accept: '.json,application/json', class: 'hv-hidden',
      onchange: () => void this.load(file) });
    this.status = el('div', { class: 'hv-path-status' });
    parent.appendChild(el('div', { class: 'hv-overlay hv-panel hv-path' },
      el('div', { class: 'hv-title' }, 'Camera path'),
      this.list,
      el('div', { class: 'hv-row' },
        el('button', { onclick: () => this.add(), title: 'add a keyframe from the current view' }, '+ Keyframe'),
        el('button', { onclick: () => this.remove(), title: 'delete the selected keyframe' }, 'Delete'),
        el('button', { onclick: () => this.move(-1), title: 'move up' }, '↑'),
        el('button', { onclick: () => this.move(1), title: 'move down' }, '↓')),
      el('div', { class: 'hv-row' }, el('label', {}, 'Duration ', this.duration), el('label', {}, 'fps ', this.fps)),
      el('div', { class: 'hv-row' }, this.playBtn, this.slider),
      el('div', { class: 'hv-row' },
        el('button', { onclick: () => download(new Blob([JSON.stringify(this.path.toJSON(), null, 2)], { type: 'application/json' }), 'camera-path.json') }, 'Save'),
        el('button', { onclick: () => file.click() }, 'Load'), file, this.recordBtn),
      this.status));
    player.onChange = () => this.refreshPlayback();
    this.refresh();
  }

  private get path(): CameraPath {
    return this.player.path;
  }

  private edit(f: () => void): void {
    try {
      f();
      this.setStatus('');
    } catch (e) {
      this.setStatus((e as Error).message);
    }
    this.refresh();
  }

  private add(): void {
    const at = this.selected >= 0 ? this.selected + 1 : this.path.keyframes.length;
    this.edit(() => { this.selected = this.path.add(this.viewer.getPose(), at); });
  }

  private remove(): void {
    if (this.selected < 0) return;
    this.edit(() => this.path.remove(this.selected));
    this.selected = Math.min(this.selected, this.path.keyframes.length - 1);
    this.refresh();
  }

  private move(delta: number): void {
    if (this.selected < 0) return;
    this.edit(() => { this.selected = this.path.move(this.selected, delta); });
  }

  private select(i: number): void {
    this.selected = i;
    const k = this.path.keyframes[i];
    this.player.pause();
    this.player.seek(k.time);
    this.refresh();
  }

  private togglePlay(): void {
    if (this.player.playing) this.player.pause();
    else this.edit(() => this.player.play({ loop: true }));
  }

  private async load(input: HTMLInputElement): Promise<void> {
    const f = input.files?.[0];
    input.value = '';
    if (!f) return;
    try {
      this.player.setPath(CameraPath.fromJSON(JSON.parse(await f.text())));
      this.selected = -1;
      this.setStatus(`loaded ${f.name}`);
    } catch (e) {
      this.setStatus(`${f.name}: ${(e as Error).message}`);
    }
    this.refresh();
  }

  private async record(): Promise<void> {
    this.recordBtn.disabled = true;
    this.setStatus('recording…');
    try {
      const r = await recordPath(this.viewer, this.player);
      download(r.blob, r.mimeType.includes('mp4') ? 'camera-path.mp4' : 'camera-path.webm');
      this.setStatus(`recorded ${r.seconds.toFixed(1)} s (${mb(r.blob.size)} MB)`);
    } catch (e) {
      this.setStatus((e as Error).message);
    } finally {
      this.recordBtn.disabled = false;
    }
  }

  private setStatus(s: string): void {
    this.status.textContent = s;
  }

  refresh(): void {
    this.duration.value = String(this.path.duration);
    this.fps.value = String(this.path.fps);
    this.list.replaceChildren(...this.path.keyframes.map((k, i) => el('li', {
      class: i === this.selected ? 'hv-selected' : '', onclick: () => this.select(i),
    }, `t = ${k.time.toFixed(2)} s · fov ${k.fovY.toFixed(0)}°`)));
    this.refreshPlayback();
  }

  private refreshPlayback(): void {
    this.playBtn.textContent = this.player.playing ? 'Pause' : 'Play';
    const d = this.path.duration;
    this.slider.value = String(d > 0 ? Math.round((1000 * this.player.time) / d) : 0);
  }
}
