/**
 * What a tour step shows besides its camera (docs/publish.md, issue 31): the saved measurement, the
 * section plane and the overlay, in the format of `publish/tour_state.py`. `StepStateHost` applies a
 * step's state to a viewer (the tour player calls it on every step, in the app, the embed and the
 * exported site alike) and `captureState` reads the current one when a step is added.
 *
 * A state replays exactly: a key that is null is "not shown" (section off, overlay off, no
 * measurement). A step whose state is null (tours saved before states) leaves the view as it is.
 */

import * as THREE from 'three';

import type { EvidenceOverlay } from './overlay';
import type { Vec3 } from './pick';
import { currentSection, setSection, type SectionSpec } from './section';
import type { Viewer } from './viewer';

export type TourOverlay = 'evidence';

/** A measurement as a step stores it: what was shown (the server resolved a saved one's id). */
export interface TourMeasurement {
  id?: string | null;
  kind: string;
  points: Vec3[];
  label?: string;
  value: number;
  text: string;
}

export interface StepState {
  measurement: TourMeasurement | null;
  section: SectionSpec | null;
  overlay: TourOverlay | null;
}

/** The state as a step sends it to the server: a saved measurement by its id. */
export interface StepStateInput {
  measurement: string | null;
  section: SectionSpec | null;
  overlay: TourOverlay | null;
}

const SVG = 'http://www.w3.org/2000/svg';
const LABEL_STYLE = 'position:absolute;transform:translate(-50%,-130%);background:rgba(20,20,24,.85);color:#ff0;'
  + 'font:13px/1.3 system-ui,sans-serif;padding:2px 6px;border-radius:4px;pointer-events:none;white-space:nowrap;z-index:4';

/** A measurement drawn over the canvas (points, the line through them, its readout at the last
 *  point), re-projected after every frame. Not an `hv-overlay`: it shows with `?ui=0` too. */
export class MeasurementMarks {
  readonly svg: SVGSVGElement;
  readonly label: HTMLElement;
  measurement: TourMeasurement | null = null;

  constructor(parent: HTMLElement, private readonly viewer: Viewer) {
    this.svg = document.createElementNS(SVG, 'svg');
    this.svg.setAttribute('class', 'hv-measure-layer hv-tour-marks');
    this.label = document.createElement('div');
    this.label.className = 'hv-tour-readout';
    this.label.setAttribute('style', LABEL_STYLE);
    this.label.hidden = true;
    parent.append(this.svg, this.label);
    viewer.afterFrame.push(() => this.draw());
  }

  show(m: TourMeasurement | null): void {
    this.measurement = m;
    this.draw();
  }

  private draw(): void {
    const m = this.measurement;
    const w = this.viewer.canvas.clientWidth;
    const h = this.viewer.canvas.clientHeight;
    this.svg.setAttribute('viewBox', `0 0 ${w} ${h}`);
    const xy = (m?.points ?? []).map((p) => {
      const v = new THREE.Vector3(...p).project(this.viewer.viewCamera);
      return [((v.x + 1) / 2) * w, ((1 - v.y) / 2) * h, v.z];
    });
    const seen = xy.filter((q) => q[2] < 1);
    let s = seen.length > 1 ? `<polyline points="${seen.map((q) => `${q[0].toFixed(1)},${q[1].toFixed(1)}`).join(' ')}" />` : '';
    for (const q of seen) s += `<circle cx="${q[0].toFixed(1)}" cy="${q[1].toFixed(1)}" r="4" />`;
    if (s !== this.svg.innerHTML) this.svg.innerHTML = s;
    const last = seen[seen.length - 1];
    this.label.hidden = !m || !last;
    if (m && last) {
      const text = `${m.label ? `${m.label}: ` : ''}${m.text}`;
      if (this.label.textContent !== text) this.label.textContent = text;
      this.label.style.left = `${last[0].toFixed(1)}px`;
      this.label.style.top = `${last[1].toFixed(1)}px`;
    }
  }

  remove(): void {
    this.svg.remove();
    this.label.remove();
  }
}

/** Applies steps' states to one viewer: its section uniforms, an evidence overlay, and marks. */
export class StepStateHost {
  readonly marks: MeasurementMarks;

  constructor(parent: HTMLElement, private readonly viewer: Viewer, private readonly evidence: EvidenceOverlay | null) {
    this.marks = new MeasurementMarks(parent, viewer);
  }

  /** Show `state` (null: leave the view as it is). Resolves to the notes of what could not be
   *  shown (an evidence map this asset lacks), for the tour panel to say. */
  async apply(state: StepState | null | undefined): Promise<string[]> {
    if (!state) return [];
    const notes: string[] = [];
    setSection(this.viewer, state.section ?? { mode: 'off', normal: [0, 0, 1], offset: 0, thickness: 0 });
    this.marks.show(state.measurement ?? null);
    const wantEvidence = state.overlay === 'evidence';
    if (this.evidence && (this.evidence.on !== wantEvidence)) {
      try {
        await this.evidence.setOn(wantEvidence);
      } catch (e) {
        notes.push(`This step shows the evidence map, which cannot be shown here: ${(e as Error).message}`);
      }
    } else if (wantEvidence && !this.evidence) {
      notes.push('This step shows the evidence map, which this page cannot show.');
    }
    return notes;
  }

  remove(): void {
    this.marks.remove();
  }
}

/** The state to save with a new step: the viewer's section, the evidence overlay, and the saved
 *  measurement shown (by its id; an unsaved one cannot be replayed, so it is left out). */
export function captureState(viewer: Viewer, evidence: EvidenceOverlay | null, measurementId: string | null): StepStateInput {
  const s = currentSection(viewer);
  return { measurement: measurementId, section: s.mode === 'off' ? null : s, overlay: evidence?.on ? 'evidence' : null };
}
