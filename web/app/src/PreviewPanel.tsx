/**
 * The live preview: the latest frame the worker rendered from the model being trained. It opens
 * at the first training photo's camera with that photo beside it and the PSNR of the render
 * against it; ◀ / ▶ (or the menu) step through the capture's cameras -- training photos, then the
 * held-out ones the model never trains on -- and a drag (or the arrow keys; wheel or +/- to zoom)
 * orbits from there. The capture's cameras are drawn as frustums over the frame. Controls:
 * resolution, output, model, and the train : render ratio with the share the worker achieved. The
 * next request goes out when a frame arrives (the server keeps only the latest request).
 */

import { useEffect, useImperativeHandle, useRef, useState, type KeyboardEvent, type MutableRefObject, type Ref } from 'react';

import type { JobSocket, SceneSummary, SceneViews } from './api';
import { drawFrustums, type Frustum } from './frustums';
import { DEFAULT_ORBIT, dragOrbit, orbitC2w, orbitFromCameras, orbitFromEye, zoomOrbit, type Orbit } from './orbit';

export interface PreviewControls {
  requestNow(): void;
  frameArrived(): void;
}

type Output = 'rgb' | 'depth' | 'opacity';
type Model = 'continuous' | 'binary';
export const DEFAULT_PREVIEW_SIZE = 256;

function pct(x: number | null): string {
  return x === null ? '–' : `${(100 * x).toFixed(1)} %`;
}

/** Index of view `i` (of the list: training first, then held out) within its own split. */
function splitIndex(views: SceneViews, i: number): number {
  const split = views.views[i].split;
  return views.views.slice(0, i).filter((v) => v.split === split).length;
}

export function PreviewPanel({ ref, socket, frame, active, renderShare, renderShareTotal, scene, views, pid }: {
  ref: Ref<PreviewControls>;
  scene: SceneSummary | null;
  views: SceneViews | null;
  pid: string;
  socket: MutableRefObject<JobSocket | null>;
  frame: { url: string; ev: Record<string, unknown> | null; n: number } | null;
  active: boolean;
  renderShare: number | null;
  renderShareTotal: number | null;
}) {
  const [orbit, setOrbit] = useState<Orbit>(DEFAULT_ORBIT);
  const [view, setView] = useState<number | null>(null); // a capture camera, or null: free orbit
  const [size, setSize] = useState(DEFAULT_PREVIEW_SIZE);
  const [output, setOutput] = useState<Output>('rgb');
  const [model, setModel] = useState<Model>('continuous');
  const [ratio, setRatio] = useState(0.9);
  const [showFrustums, setShowFrustums] = useState(true);
  const state = useRef({ orbit, view, size, output, model, ratio, active, views });
  state.current = { orbit, view, size, output, model, ratio, active, views };
  const drag = useRef<{ x: number; y: number; id: number } | null>(null);
  const lastSent = useRef(0);
  const pending = useRef<number | undefined>(undefined);
  const canvas = useRef<HTMLCanvasElement>(null);

  /** The camera the next request asks for (a view's exact camera, or the orbit's). */
  const camera = () => {
    const s = state.current;
    if (s.view !== null && s.views && s.views.views[s.view]) {
      const v = s.views.views[s.view];
      return { c2w: v.c2w, fovY: v.fovY, aspect: v.width / v.height };
    }
    return { c2w: orbitC2w(s.orbit), fovY: s.orbit.fovY, aspect: 1 };
  };
  const send = () => {
    const s = state.current;
    if (!s.active) return;
    lastSent.current = performance.now();
    const cam = camera();
    const height = Math.max(8, Math.round(s.size / cam.aspect));
    const msg: Record<string, unknown> = { c2w: cam.c2w, fovY: cam.fovY, width: s.size, height, output: s.output, model: s.model };
    if (s.view !== null && s.views) msg.view = { split: s.views.views[s.view].split, index: splitIndex(s.views, s.view) };
    socket.current?.send({ preview: msg, ratio: s.ratio });
  };
  /** Send soon, at most every 100 ms while dragging. */
  const sendSoon = () => {
    if (pending.current !== undefined) return;
    const wait = Math.max(0, 100 - (performance.now() - lastSent.current));
    pending.current = window.setTimeout(() => { pending.current = undefined; send(); }, wait);
  };
  useImperativeHandle(ref, () => ({ requestNow: send, frameArrived: send }));
  // a changed control is a new request at once
  useEffect(() => { send(); }, [size, output, model, ratio, active, view]); // eslint-disable-line react-hooks/exhaustive-deps
  useEffect(() => () => window.clearTimeout(pending.current), []);
  // once the capture is known, open at the first training photo's camera (unless the user moved)
  const moved = useRef(false);
  useEffect(() => {
    if (moved.current) return;
    if (views && views.views.length) {
      state.current.view = 0;
      setView(0);
    } else if (scene) {
      const o = orbitFromCameras(scene.cameras);
      state.current.orbit = o;
      setOrbit(o);
      send();
    }
  }, [scene, views]); // eslint-disable-line react-hooks/exhaustive-deps

  const move = (o: Orbit) => {
    moved.current = true;
    state.current.orbit = o;
    state.current.view = null;
    setView(null);
    setOrbit(o);
    sendSoon();
  };
  /** The orbit that starts where the current camera is (a view's, or the orbit itself). */
  const here = (): Orbit => {
    const s = state.current;
    if (s.view !== null && s.views) {
      const v = s.views.views[s.view];
      return orbitFromEye([v.c2w[12], v.c2w[13], v.c2w[14]], s.views.target, v.fovY);
    }
    return s.orbit;
  };
  const step = (delta: number) => {
    if (!views || !views.views.length) return;
    moved.current = true;
    const n = views.views.length;
    const i = (((view ?? -1) + delta) % n + n) % n;
    state.current.view = i;
    setView(i);
  };
  const onKey = (e: KeyboardEvent) => {
    const o = here();
    const k: Record<string, () => Orbit> = {
      ArrowLeft: () => dragOrbit(o, -20, 0, 360), ArrowRight: () => dragOrbit(o, 20, 0, 360),
      ArrowUp: () => dragOrbit(o, 0, 10, 360), ArrowDown: () => dragOrbit(o, 0, -10, 360),
      '+': () => zoomOrbit(o, -150), '-': () => zoomOrbit(o, 150),
    };
    if (k[e.key]) {
      e.preventDefault();
      move(k[e.key]());
    }
  };
  const ev = frame?.ev ?? null;
  const fw = Number(ev?.width ?? size);
  const fh = Number(ev?.height ?? size);
  // the frustums of the capture's cameras, seen from the camera of the frame on screen
  useEffect(() => {
    const c = canvas.current;
    if (!c) return;
    c.width = fw;
    c.height = fh;
    if (!views || !showFrustums) {
      c.getContext('2d')?.clearRect(0, 0, fw, fh);
      return;
    }
    const cam = camera();
    const t = views.target;
    const scale = views.views.reduce((a, v) => a + Math.hypot(v.c2w[12] - t[0], v.c2w[13] - t[1], v.c2w[14] - t[2]), 0)
      / Math.max(1, views.views.length);
    const fr: Frustum[] = views.views.map((v, i) => ({ c2w: v.c2w, fovY: v.fovY, aspect: v.width / v.height,
      highlight: i === view, heldOut: v.split === 'test' }));
    c.dataset.drawn = String(drawFrustums(c, cam, fr, 0.12 * scale));
  }, [frame, views, showFrustums, view, orbit]); // eslint-disable-line react-hooks/exhaustive-deps

  const current = view !== null && views ? views.views[view] : null;
  const psnr = typeof ev?.psnr === 'number' && ev?.view ? ev.psnr : null;
  const evView = ev?.view as { split: string; index: number } | undefined;
  const sameView = current && evView && views && evView.split === current.split && evView.index === splitIndex(views, view!);
  return (
    <div className="preview">
      <h2 id="preview-title">Live preview</h2>
      {views && views.views.length ? (
        <div className="row preview-views">
          <button type="button" onClick={() => step(-1)} aria-label="previous camera">◀</button>
          <select aria-label="camera of the preview" value={view ?? ''} data-testid="preview-view"
                  onChange={(e) => { moved.current = true; const i = e.target.value === '' ? null : Number(e.target.value); state.current.view = i; if (i === null) state.current.orbit = here(); setView(i); }}>
            <option value="">free orbit</option>
            {views.views.map((v, i) => <option key={i} value={i}>{`${i + 1}. ${v.label} (${v.split === 'train' ? 'training' : 'held out'})`}</option>)}
          </select>
          <button type="button" onClick={() => step(1)} aria-label="next camera">▶</button>
          <label className="inline"><input type="checkbox" checked={showFrustums} onChange={(e) => setShowFrustums(e.target.checked)} /> cameras</label>
        </div>
      ) : null}
      <div className={`preview-pair${current ? ' with-photo' : ''}`}>
        <div className="preview-view" tabIndex={0} role="application" aria-labelledby="preview-title"
             aria-describedby="preview-help" onKeyDown={onKey} style={{ aspectRatio: `${fw} / ${fh}` }}
             onPointerDown={(e) => { drag.current = { x: e.clientX, y: e.clientY, id: e.pointerId }; e.currentTarget.setPointerCapture(e.pointerId); }}
             onPointerMove={(e) => {
               const d = drag.current;
               if (!d || d.id !== e.pointerId) return;
               const o = dragOrbit(here(), e.clientX - d.x, e.clientY - d.y, e.currentTarget.clientWidth);
               drag.current = { ...d, x: e.clientX, y: e.clientY };
               move(o);
             }}
             onPointerUp={() => { if (drag.current) { drag.current = null; send(); } }}
             onWheel={(e) => move(zoomOrbit(here(), e.deltaY))}>
          {frame ? (
            <img className="preview-img" src={frame.url} alt={`preview of the model at step ${ev?.step ?? '?'} (${ev?.output ?? output})`}
                 draggable={false} data-frames={frame.n} data-output={String(ev?.output ?? '')}
                 data-model={String(ev?.model ?? '')} data-width={String(ev?.width ?? '')} data-height={String(ev?.height ?? '')}
                 data-psnr={psnr === null ? '' : String(psnr)} />
          ) : (
            <p className="preview-empty">{active ? 'The preview starts with training (after the capture).' : 'No preview: the job is not running.'}</p>
          )}
          <canvas ref={canvas} className="preview-frustums" aria-hidden="true" />
        </div>
        {current ? (
          <figure className="preview-photo">
            <img src={`/api/projects/${pid}/views/${view}/photo?size=${Math.max(size, 256)}`} alt={`the photo ${current.label}`} />
            <figcaption className="small">
              {current.split === 'train' ? 'Training photo' : 'Held-out photo (never trained on)'} {current.label}
            </figcaption>
          </figure>
        ) : null}
      </div>
      <p className="small" data-testid="preview-psnr" aria-live="polite">
        {current ? (sameView && psnr !== null
          ? <>PSNR of the preview against this photo: <strong>{psnr.toFixed(2)} dB</strong>{evView?.split === 'test' ? ' (held out: a view the model never saw)' : ' (a photo it trains on)'}. Training photos reach higher PSNR than new views; 25 dB and up looks close.</>
          : 'Rendering this camera…') : 'Free orbit: pick a camera above to compare the model with its photo.'}
      </p>
      <p id="preview-help" className="muted small">Drag (or arrow keys) to orbit from this camera, wheel (or + / −) to zoom.
        {ev ? ` Frame ${frame?.n}: step ${ev.step}, ${ev.width}×${ev.height}, ${Number(ev.render_seconds ?? 0).toFixed(2)} s to render.` : ''}</p>
      <div className="preview-controls">
        <label><span>Resolution: {size} px</span>
          <input type="range" name="resolution" min={64} max={512} step={32} value={size}
                 onChange={(e) => setSize(Number(e.target.value))} />
        </label>
        <fieldset><legend>Output</legend>
          {(['rgb', 'depth', 'opacity'] as Output[]).map((o) => (
            <label key={o} className="inline"><input type="radio" name="output" value={o} checked={output === o}
                                                     onChange={() => setOutput(o)} /> {o === 'rgb' ? 'RGB' : o}</label>
          ))}
        </fieldset>
        <fieldset><legend>Model</legend>
          {(['continuous', 'binary'] as Model[]).map((m) => (
            <label key={m} className="inline"><input type="radio" name="model" value={m} checked={model === m}
                                                     onChange={() => setModel(m)} /> {m}{m === 'binary' ? ' (what ships)' : ''}</label>
          ))}
        </fieldset>
        <label><span>Train : render = {Math.round(ratio * 100)} : {Math.round((1 - ratio) * 100)}</span>
          <input type="range" name="ratio" min={0.1} max={1} step={0.05} value={ratio}
                 onChange={(e) => setRatio(Number(e.target.value))} />
        </label>
        <p className="muted small" data-testid="achieved">Achieved: previews took {pct(renderShare)} of the last 20 s
          ({pct(renderShareTotal)} of the run); the limit is {pct(1 - ratio)}.</p>
      </div>
    </div>
  );
}
