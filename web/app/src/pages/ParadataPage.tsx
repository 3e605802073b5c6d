/**
 * Paradata, readable (docs/publish.md): how the project's model was made -- its inputs with their
 * hashes and cameras, the capture's statistics, the software, every training setting and the
 * machine, the held-out figures, the scale and each transform -- from
 * GET /api/projects/{id}/paradata.json, which is also linked for download.
 */

import { useEffect, useState } from 'react';

import { api } from '../api';
import { ErrorBox } from '../components';

type Json = Record<string, any>; // eslint-disable-line @typescript-eslint/no-explicit-any

const fmt = (v: unknown): string => (v === null || v === undefined ? '—' : typeof v === 'number'
  ? (Number.isInteger(v) ? String(v) : v.toFixed(3)) : typeof v === 'object' ? JSON.stringify(v) : String(v));

function Rows({ obj, keys }: { obj: Json | null | undefined; keys?: string[] }) {
  if (!obj) return <p className="muted">Not recorded.</p>;
  return (
    <table className="paradata-rows"><tbody>
      {(keys ?? Object.keys(obj)).map((k) => <tr key={k}><th scope="row">{k}</th><td>{fmt(obj[k])}</td></tr>)}
    </tbody></table>
  );
}

export function ParadataPage({ pid }: { pid: string }) {
  const [p, setP] = useState<Json | null>(null);
  const [error, setError] = useState<string | null>(null);
  useEffect(() => { api<Json>(`/api/projects/${pid}/paradata.json`).then(setP).catch((e) => setError(e.message)); }, [pid]);
  if (error) return <section><h1 tabIndex={-1}>Paradata</h1><ErrorBox message={error} /></section>;
  if (!p) return <section><h1 tabIndex={-1}>Paradata</h1><p role="status">Loading…</p></section>;
  const c = p.capture ?? {};
  const t = p.training ?? {};
  const ev = p.evaluation ?? {};
  return (
    <section className="paradata-page">
      <div className="row spread">
        <h1 tabIndex={-1}>How this model was made</h1>
        <div className="row"><a href={`#/projects/${pid}`}>Project</a>{' '}
          <a className="button" href={`/api/projects/${pid}/paradata.json`} download="paradata.json">paradata.json</a></div>
      </div>
      <p className="muted">Recorded {fmt(p.made)}. Each part maps to a CIDOC-CRM / CRMdig class (docs/publish.md).</p>
      <h2>Capture</h2>
      {c.method == null && c.registered == null ? <p className="muted">No capture recorded for this project.</p> : (
      <p>{fmt(c.method)}: <strong>{fmt(c.registered)}</strong> of {fmt(c.total)} images placed
        {c.reprojection_error_px != null ? `, mean reprojection error ${fmt(c.reprojection_error_px)} px` : ''}, {fmt(c.points)} points.</p>)}
      {c.skipped?.length ? <ul className="skipped">{c.skipped.map((s: Json, i: number) => <li key={i}>{s.file}: {s.reason}</li>)}</ul> : null}
      {c.unregistered?.length ? <p>Not placed: {c.unregistered.join(', ')}</p> : null}
      <h2>Inputs ({p.inputs?.length ?? 0})</h2>
      <table className="paradata-inputs">
        <thead><tr><th scope="col">File</th><th scope="col">Size</th><th scope="col">Pixels</th><th scope="col">Camera</th><th scope="col">SHA-256</th></tr></thead>
        <tbody>{(p.inputs ?? []).map((f: Json) => (
          <tr key={f.name}><td>{f.name}</td><td>{(f.bytes / 1e3).toFixed(1)} kB</td><td>{f.width}×{f.height}</td>
            <td>{f.exif ? [f.exif.make, f.exif.model, f.exif.focal_length_mm && `${f.exif.focal_length_mm} mm`].filter(Boolean).join(' ') : '—'}</td>
            <td><code title={f.sha256}>{String(f.sha256).slice(0, 16)}…</code></td></tr>))}</tbody>
      </table>
      <h2>Software</h2>
      <Rows obj={p.software} />
      <h2>Training</h2>
      {t.preset == null && t.steps == null ? <p className="muted">No training run recorded for this project.</p> : (
      <p>Preset {fmt(t.preset)}, {fmt(t.steps)} steps in {fmt(t.seconds)} s{t.finished ? '' : ' (not finished)'}.</p>)}
      <Rows obj={t.machine} />
      <details><summary>Every setting</summary><pre className="paradata-config">{JSON.stringify(t.config, null, 2)}</pre></details>
      <h2>Evaluation</h2>
      {ev.asset ? <Rows obj={ev.asset.metrics ?? ev.asset} /> : <p className="muted">No held-out evaluation of the asset.</p>}
      {ev.training_heldout_psnr?.length ? <p>Held-out PSNR during training: {ev.training_heldout_psnr.map((h: Json) =>
        `step ${h.step}: ${fmt(h.binary ?? h.continuous)} dB`).join(' · ')}</p> : null}
      <h2>Scale</h2>
      <Rows obj={p.scale} />
      <h2>Transforms</h2>
      <ol className="paradata-transforms">{(p.transforms ?? []).map((x: Json, i: number) => (
        <li key={i}><strong>{x.from}</strong> → <strong>{x.to}</strong>: {x.note}
          <pre>{x.matrix.map((r: number[]) => r.map((v) => v.toFixed(4).padStart(9)).join(' ')).join('\n')}</pre></li>))}</ol>
    </section>
  );
}
