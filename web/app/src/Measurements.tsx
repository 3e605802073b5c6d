/**
 * Measuring on the viewer page: the viewer core's measuring tool (web/src/measure.ts, its panel in
 * the side bar), saving a finished measurement with a label, the list of saved ones (delete; they
 * come from the API, so they survive a reload), and the project's scale: the method and residual,
 * or an "unscaled" badge, set from two points picked on the model or two photos and a distance
 * typed in metres (POST /api/projects/ID/scale), or removed. A viewer of the project measures and
 * saves; deleting a measurement and the scale are the editors' (`canEdit`), as the server rules.
 */

import { useEffect, useRef, useState, type FormEvent, type RefObject } from 'react';

import { MeasureTool, type MeasureResult } from '../../src/measure';
import { pickSurface, type Vec3 } from '../../src/pick';
import { formatLength, type ScaleInfo } from '../../src/units';
import { api } from './api';
import { ErrorBox } from './components';
import type { Embedded } from './pages/ViewerPage';

export interface SavedMeasurement {
  id: string;
  kind: MeasureResult['kind'];
  points: Vec3[];
  plane: MeasureResult['plane'];
  label: string;
  value: number;
  created: number;
}

export function readout(m: { kind: string; value: number }, scale: ScaleInfo): string {
  return m.kind === 'angle' ? `${m.value.toFixed(1)}°` : formatLength(m.value, scale);
}

export function Measurements({ pid, embedded, box, scale, onScale, canEdit = true }: {
  pid: string; embedded: Embedded; box: RefObject<HTMLDivElement | null>; scale: ScaleInfo; onScale: (s: ScaleInfo) => void;
  canEdit?: boolean;
}) {
  const panel = useRef<HTMLDivElement>(null);
  const tool = useRef<MeasureTool | null>(null);
  const [saved, setSaved] = useState<SavedMeasurement[]>([]);
  const [pending, setPending] = useState<MeasureResult | null>(null);
  const [label, setLabel] = useState('');
  const [error, setError] = useState<string | null>(null);

  const reload = () => api<SavedMeasurement[]>(`/api/projects/${pid}/measurements`).then(setSaved).catch((e) => setError(e.message));
  useEffect(() => { void reload(); }, [pid]); // eslint-disable-line react-hooks/exhaustive-deps

  useEffect(() => {
    if (!box.current || !panel.current) return;
    const t = new MeasureTool(box.current, embedded.viewer, scale, panel.current);
    t.onMeasure.push((r) => { setPending(r); setLabel(''); });
    tool.current = t;
    embedded.tools.measure = t;
    window.hnerfApp = { ...window.hnerfApp, measure: t };
    return () => { embedded.tools.measure = null; t.setActive(false); t.root.remove(); box.current?.querySelector('.hv-measure-layer')?.remove(); };
  }, [embedded]); // eslint-disable-line react-hooks/exhaustive-deps
  useEffect(() => { tool.current?.setScale(scale); }, [scale]);

  const save = async (e: FormEvent) => {
    e.preventDefault();
    if (!pending) return;
    try {
      const m = await api<SavedMeasurement>(`/api/projects/${pid}/measurements`, { method: 'POST', json: { kind: pending.kind, points: pending.points, plane: pending.plane, label } });
      tool.current?.show(m); // shown as the saved one (with its id): a tour step added now includes it
      setPending(null);
      setError(null);
      await reload();
    } catch (err) {
      setError((err as Error).message);
    }
  };
  const remove = async (m: SavedMeasurement) => {
    try {
      await api(`/api/projects/${pid}/measurements/${m.id}`, { method: 'DELETE' });
      await reload();
    } catch (err) {
      setError((err as Error).message);
    }
  };

  return (
    <section className="measurements" aria-labelledby="measure-title">
      <h2 id="measure-title">Measurements</h2>
      <div ref={panel} className="measure-tool" />
      {pending ? (
        <form className="measure-save" onSubmit={save} aria-label="Save the measurement">
          <p><strong>{pending.kind}</strong>: {readout(pending, scale)}</p>
          <label><span>Label</span><input name="measure-label" value={label} onChange={(e) => setLabel(e.target.value)} /></label>
          <div className="row"><button type="submit" className="primary">Save measurement</button>
            <button type="button" onClick={() => setPending(null)}>Discard</button></div>
        </form>
      ) : null}
      <ErrorBox message={error} />
      {saved.length === 0 ? <p className="muted">No measurements saved.</p> : (
        <ol className="measure-list">
          {saved.map((m) => (
            <li key={m.id} className="measure-item">
              <span className="measure-text">{m.label ? `${m.label}: ` : ''}{m.kind} {readout(m, scale)}</span>{' '}
              <button onClick={() => tool.current?.show(m)} aria-label={`Show measurement ${m.label || m.kind}`}>Show</button>{' '}
              {canEdit ? <button className="danger" onClick={() => void remove(m)} aria-label={`Delete measurement ${m.label || m.kind}`}>Delete</button> : null}
            </li>
          ))}
        </ol>
      )}
      {canEdit ? <ScaleForm pid={pid} embedded={embedded} scale={scale} onScale={(s) => { onScale(s); void reload(); }}
                            onPick={() => tool.current?.setActive(false)} /> : <ScaleNow scale={scale} />}
    </section>
  );
}

function ScaleForm({ pid, embedded, scale, onScale, onPick }: {
  pid: string; embedded: Embedded; scale: ScaleInfo; onScale: (s: ScaleInfo) => void; onPick: () => void;
}) {
  const [how, setHow] = useState<'points' | 'cameras'>('points');
  const [points, setPoints] = useState<Vec3[]>([]);
  const picked = useRef<Vec3[]>([]);
  const [picking, setPicking] = useState(false);
  const [cams, setCams] = useState<[string, string]>(['', '']);
  const [metres, setMetres] = useState('');
  const [hint, setHint] = useState('');
  const [error, setError] = useState<string | null>(null);
  const views = embedded.viewer.views;

  useEffect(() => {
    if (!picking) return;
    const canvas = embedded.viewer.canvas;
    let down: { x: number; y: number } | null = null;
    const onDown = (e: PointerEvent) => { down = { x: e.clientX, y: e.clientY }; };
    const onUp = (e: PointerEvent) => {
      if (!down || Math.hypot(e.clientX - down.x, e.clientY - down.y) > 4) return;
      const r = canvas.getBoundingClientRect();
      const hit = pickSurface(embedded.viewer, e.clientX - r.left, e.clientY - r.top);
      if (!hit) { setHint('No surface under the cursor (empty sky): click on the model. No point was added.'); return; }
      const next = [...picked.current, hit.point].slice(-2);
      picked.current = next;
      setPoints(next);
      if (next.length === 2) { setPicking(false); setHint('Two points picked: type their distance in metres.'); }
      else setHint('Click the second point.');
    };
    canvas.addEventListener('pointerdown', onDown);
    canvas.addEventListener('pointerup', onUp);
    return () => { canvas.removeEventListener('pointerdown', onDown); canvas.removeEventListener('pointerup', onUp); };
  }, [picking, embedded]);

  const submit = async (e: FormEvent) => {
    e.preventDefault();
    const body = how === 'points' ? { points, distance_m: Number(metres) } : { cameras: cams, distance_m: Number(metres) };
    try {
      const s = await api<ScaleInfo>(`/api/projects/${pid}/scale`, { method: 'POST', json: body });
      setError(null);
      setHint('');
      onScale(s);
    } catch (err) {
      setError((err as Error).message);
    }
  };
  const unset = async () => {
    try { onScale(await api<ScaleInfo>(`/api/projects/${pid}/scale`, { method: 'DELETE' })); } catch (err) { setError((err as Error).message); }
  };

  return (
    <form className="scale-form" onSubmit={submit} aria-label="Scale">
      <h3>Scale</h3>
      {scale.metres_per_unit === null ? <p><span className="badge unscaled">unscaled</span> lengths are in scene units</p> : (
        <p className="scale-now">1 unit = {formatLength(1, { ...scale, residual: null })} · method {scale.method}
          {scale.residual ? ` · ± ${(scale.residual * 100).toPrecision(2)} %` : ''}{' '}
          {scale.method === 'sensor'
            // the sensor's scale cannot be removed (it would come straight back): say where it is from
            ? <span className="muted small scale-source">{scale.note || 'from the depth sensor'}; set a known length below to replace it</span>
            : <button type="button" onClick={() => void unset()}>Remove scale</button>}</p>
      )}
      <div className="row">
        <label><input type="radio" name="scale-how" checked={how === 'points'} onChange={() => setHow('points')} /> two points on the model</label>
        <label><input type="radio" name="scale-how" checked={how === 'cameras'} disabled={!views.length} onChange={() => setHow('cameras')} /> two photos</label>
      </div>
      {how === 'points' ? (
        <div className="row">
          <button type="button" aria-pressed={picking} onClick={() => { onPick(); picked.current = []; setPoints([]); setPicking(true); setHint('Click the first point.'); }}>Pick two points</button>
          <span className="muted small">{points.length}/2 picked</span>
        </div>
      ) : (
        <div className="row">
          {[0, 1].map((k) => (
            <select key={k} aria-label={`photo ${k + 1}`} value={cams[k]} onChange={(e) => { const c = [...cams] as [string, string]; c[k] = e.target.value; setCams(c); }}>
              <option value="">photo {k + 1}…</option>
              {views.map((v) => <option key={v.name} value={v.name}>{v.label ?? v.name}</option>)}
            </select>
          ))}
        </div>
      )}
      <label><span>Distance (m)</span><input name="scale-distance" inputMode="decimal" value={metres} onChange={(e) => setMetres(e.target.value)} /></label>
      <button type="submit">Set scale</button>
      <p className="muted small" role="status">{hint}</p>
      <ErrorBox message={error} />
    </form>
  );
}

/** The project's scale as text, for those who may not set it. */
function ScaleNow({ scale }: { scale: ScaleInfo }) {
  return (
    <div className="scale-form" aria-label="Scale">
      <h3>Scale</h3>
      {scale.metres_per_unit === null ? <p><span className="badge unscaled">unscaled</span> lengths are in scene units</p> : (
        <p className="scale-now">1 unit = {formatLength(1, { ...scale, residual: null })} · method {scale.method}
          {scale.residual ? ` · ± ${(scale.residual * 100).toPrecision(2)} %` : ''}</p>
      )}
    </div>
  );
}
