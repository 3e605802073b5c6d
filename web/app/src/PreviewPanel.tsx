/**
 * The live preview: the latest frame the worker rendered from the model being trained, an orbit
 * camera (drag, or the arrow keys; wheel or +/- to zoom) whose every move sends a new request,
 * and the request's controls: resolution, output, model, and the train : render ratio with the
 * share the worker achieved. The next request goes out when a frame arrives (the server keeps
 * only the latest request).
 */

import { useEffect, useImperativeHandle, useRef, useState, type KeyboardEvent, type MutableRefObject, type Ref } from 'react';

import type { JobSocket, SceneSummary } from './api';
import { DEFAULT_ORBIT, dragOrbit, orbitC2w, orbitFromCameras, zoomOrbit, type Orbit } from './orbit';

export interface PreviewControls {
  requestNow(): void;
  frameArrived(): void;
}

type Output = 'rgb' | 'depth' | 'opacity';
type Model = 'continuous' | 'binary';

function pct(x: number | null): string {
  return x === null ? '–' : `${(100 * x).toFixed(1)} %`;
}

export function PreviewPanel({ ref, socket, frame, active, renderShare, renderShareTotal, scene }: {
  ref: Ref<PreviewControls>;
  scene: SceneSummary | null;
  socket: MutableRefObject<JobSocket | null>;
  frame: { url: string; ev: Record<string, unknown> | null; n: number } | null;
  active: boolean;
  renderShare: number | null;
  renderShareTotal: number | null;
}) {
  const [orbit, setOrbit] = useState<Orbit>(DEFAULT_ORBIT);
  const [size, setSize] = useState(128);
  const [output, setOutput] = useState<Output>('rgb');
  const [model, setModel] = useState<Model>('continuous');
  const [ratio, setRatio] = useState(0.8);
  const state = useRef({ orbit, size, output, model, ratio, active });
  state.current = { orbit, size, output, model, ratio, active };
  const drag = useRef<{ x: number; y: number; id: number } | null>(null);
  const lastSent = useRef(0);
  const pending = useRef<number | undefined>(undefined);

  const send = () => {
    const s = state.current;
    if (!s.active) return;
    lastSent.current = performance.now();
    socket.current?.send({
      preview: { c2w: orbitC2w(s.orbit), fovY: s.orbit.fovY, width: s.size, height: s.size, output: s.output, model: s.model },
      ratio: s.ratio,
    });
  };
  /** Send soon, at most every 100 ms while dragging. */
  const sendSoon = () => {
    if (pending.current !== undefined) return;
    const wait = Math.max(0, 100 - (performance.now() - lastSent.current));
    pending.current = window.setTimeout(() => { pending.current = undefined; send(); }, wait);
  };
  useImperativeHandle(ref, () => ({ requestNow: send, frameArrived: send }));
  // a changed control is a new request at once
  useEffect(() => { send(); }, [size, output, model, ratio, active]); // eslint-disable-line react-hooks/exhaustive-deps
  useEffect(() => () => window.clearTimeout(pending.current), []);
  // once the capture's cameras are known, start from a view like theirs (unless the user moved)
  const moved = useRef(false);
  useEffect(() => {
    if (!scene || moved.current) return;
    const o = orbitFromCameras(scene.cameras);
    state.current.orbit = o;
    setOrbit(o);
    send();
  }, [scene]); // eslint-disable-line react-hooks/exhaustive-deps

  const move = (o: Orbit) => {
    moved.current = true;
    state.current.orbit = o;
    setOrbit(o);
    sendSoon();
  };
  const onKey = (e: KeyboardEvent) => {
    const o = state.current.orbit;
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
  return (
    <div className="preview">
      <h2 id="preview-title">Live preview</h2>
      <div className="preview-view" tabIndex={0} role="application" aria-labelledby="preview-title"
           aria-describedby="preview-help" onKeyDown={onKey}
           onPointerDown={(e) => { drag.current = { x: e.clientX, y: e.clientY, id: e.pointerId }; e.currentTarget.setPointerCapture(e.pointerId); }}
           onPointerMove={(e) => {
             const d = drag.current;
             if (!d || d.id !== e.pointerId) return;
             const o = dragOrbit(state.current.orbit, e.clientX - d.x, e.clientY - d.y, e.currentTarget.clientWidth);
             drag.current = { ...d, x: e.clientX, y: e.clientY };
             move(o);
           }}
           onPointerUp={() => { if (drag.current) { drag.current = null; send(); } }}
           onWheel={(e) => move(zoomOrbit(state.current.orbit, e.deltaY))}>
        {frame ? (
          <img className="preview-img" src={frame.url} alt={`preview of the model at step ${ev?.step ?? '?'} (${ev?.output ?? output})`}
               draggable={false} data-frames={frame.n} data-output={String(ev?.output ?? '')}
               data-model={String(ev?.model ?? '')} data-width={String(ev?.width ?? '')} data-height={String(ev?.height ?? '')} />
        ) : (
          <p className="preview-empty">{active ? 'The preview starts with training (after the capture).' : 'No preview: the job is not running.'}</p>
        )}
      </div>
      <p id="preview-help" className="muted small">Drag (or arrow keys) to orbit, wheel (or + / −) to zoom.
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
