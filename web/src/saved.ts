/**
 * Saved measurements on the stand-alone page (`hnerf view`): the server keeps them in the asset
 * folder's `measurements.json` (GET / POST `api/measurements`, DELETE `api/measurements/ID`;
 * heritage_nerf/viewer/saved.py). A finished measurement can be saved with a label; the list
 * shows every saved one (its readout as the server gives it, under the asset's scale), with a
 * delete button. Pages served another way (an exported site, a static host) have no such
 * endpoint: the panel is then not shown at all. The web app saves through its own API instead.
 */

import type { MeasureResult, MeasureTool } from './measure';

export const SAVED_ROUTE = 'api/measurements';

export interface SavedEntry {
  id: string;
  kind: string;
  label: string;
  text: string;
  points: number[][];
}

interface Listing { writable: boolean; problem: string | null; measurements: SavedEntry[] }

function el<K extends keyof HTMLElementTagNameMap>(tag: K, attrs: Record<string, string> = {}, ...kids: Array<Node | string>) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  e.append(...kids);
  return e;
}

async function answer(res: Response): Promise<unknown> {
  const body = await res.json().catch(() => null) as { detail?: string } | null;
  if (!res.ok) throw new Error(body?.detail ?? `${res.status} ${res.statusText}`);
  return body;
}

export class SavedMeasurements {
  readonly root: HTMLElement;
  entries: SavedEntry[] = [];
  private writable = false;
  private pending: MeasureResult | null = null;
  private readonly list: HTMLUListElement;
  private readonly form: HTMLFormElement;
  private readonly label: HTMLInputElement;
  private readonly status: HTMLElement;

  private constructor(parent: HTMLElement, tool: MeasureTool, private readonly url: string) {
    this.label = el('input', { 'aria-label': 'label of the measurement', placeholder: 'label (optional)', maxlength: '500' }) as HTMLInputElement;
    const save = el('button', { type: 'submit', class: 'hv-saved-save' }, 'Save measurement');
    this.form = el('form', { class: 'hv-row hv-hidden' }, this.label, save) as HTMLFormElement;
    this.form.addEventListener('submit', (e) => { e.preventDefault(); void this.save(); });
    this.list = el('ul', { class: 'hv-saved-list' }) as HTMLUListElement;
    this.status = el('div', { class: 'hv-saved-status', role: 'status' });
    this.root = el('div', { class: 'hv-saved' }, el('div', { class: 'hv-title' }, 'Saved (measurements.json)'),
      this.form, this.list, this.status);
    parent.appendChild(this.root);
    tool.onMeasure.push((r) => { this.pending = r; this.label.value = ''; this.form.classList.toggle('hv-hidden', !this.writable); });
  }

  /** The panel inside `parent` when the page's server keeps measurements, else null. */
  static async attach(parent: HTMLElement, tool: MeasureTool, url = SAVED_ROUTE): Promise<SavedMeasurements | null> {
    let listing: Listing;
    try {
      const res = await fetch(url, { headers: { Accept: 'application/json' } });
      if (!res.ok || !(res.headers.get('Content-Type') ?? '').includes('json')) return null;
      listing = await res.json() as Listing;
      if (!Array.isArray(listing?.measurements)) return null;
    } catch {
      return null;
    }
    const s = new SavedMeasurements(parent, tool, url);
    s.show(listing);
    return s;
  }

  private show(listing: Listing): void {
    this.writable = listing.writable;
    this.entries = listing.measurements;
    this.list.replaceChildren(...this.entries.map((m) => {
      const li = el('li', {}, `${m.label || m.kind}: ${m.text}`);
      if (this.writable) {
        const del = el('button', { type: 'button', 'aria-label': `delete ${m.label || m.kind}` }, '×');
        del.addEventListener('click', () => void this.remove(m.id));
        li.append(' ', del);
      }
      return li;
    }));
    if (!this.entries.length) this.list.append(el('li', { class: 'hv-muted' }, 'none saved yet'));
    if (listing.problem) this.say(listing.problem);
    else if (!this.writable) this.say('read-only: measurements are shown, not saved');
  }

  private say(text: string): void { this.status.textContent = text; }

  async reload(): Promise<void> {
    this.show(await answer(await fetch(this.url)) as Listing);
  }

  async save(): Promise<void> {
    const r = this.pending;
    if (!r) return;
    try {
      await answer(await fetch(this.url, {
        method: 'POST', headers: { 'Content-Type': 'application/json' },
        body: JSON.stringify({ kind: r.kind, points: r.points, plane: r.plane, label: this.label.value }),
      }));
      this.pending = null;
      this.form.classList.add('hv-hidden');
      await this.reload();
      this.say('saved to measurements.json');
    } catch (e) {
      this.say(`not saved: ${(e as Error).message}`);
    }
  }

  async remove(id: string): Promise<void> {
    try {
      await answer(await fetch(`${this.url}/${encodeURIComponent(id)}`, { method: 'DELETE' }));
      await this.reload();
    } catch (e) {
      this.say(`not deleted: ${(e as Error).message}`);
    }
  }
}
