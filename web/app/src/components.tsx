/** Small shared pieces: the metadata form, an error box, a progress bar, the state badge. */

import { useEffect, useState, type FormEvent } from 'react';

import { META_FIELDS, type Meta } from './api';

export function ErrorBox({ message, advice }: { message: string | null; advice?: string }) {
  if (!message) return null;
  return (
    <div className="error" role="alert">
      <p className="error-message">{message}</p>
      {advice ? <p className="advice">{advice}</p> : null}
    </div>
  );
}

export function Bar({ fraction, label }: { fraction: number; label: string }) {
  const pct = Math.round(100 * Math.min(1, Math.max(0, fraction)));
  return (
    <div className="bar" role="progressbar" aria-label={label} aria-valuemin={0} aria-valuemax={100} aria-valuenow={pct}>
      <div className="bar-fill" style={{ width: `${pct}%` }} />
    </div>
  );
}

export function StateBadge({ state }: { state: string }) {
  return <span className={`badge badge-${state}`}>{state}</span>;
}

export function MetaForm({ initial, submitLabel, onSubmit }: {
  initial: Meta; submitLabel: string; onSubmit: (m: Meta) => Promise<void>;
}) {
  const [meta, setMeta] = useState<Meta>(initial);
  const [error, setError] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);
  const [saved, setSaved] = useState(false);
  const submit = async (e: FormEvent) => {
    e.preventDefault();
    setBusy(true);
    setError(null);
    setSaved(false);
    try {
      await onSubmit(meta);
      setSaved(true);
    } catch (err) {
      setError((err as Error).message);
    } finally {
      setBusy(false);
    }
  };
  return (
    <form className="meta-form" onSubmit={submit} aria-label="Heritage metadata">
      {META_FIELDS.map(([key, label]) => (
        <label key={key} className={key === 'description' ? 'wide' : ''}>
          <span>{label}</span>
          {key === 'description'
            ? <textarea name={key} rows={4} value={meta[key]} onChange={(e) => setMeta({ ...meta, [key]: e.target.value })} />
            : <input name={key} value={meta[key]} required={key === 'title'}
                     onChange={(e) => setMeta({ ...meta, [key]: e.target.value })} />}
        </label>
      ))}
      <div className="row wide">
        <button type="submit" disabled={busy}>{submitLabel}</button>
        <span role="status" className="muted">{saved ? 'Saved.' : ''}</span>
      </div>
      <ErrorBox message={error} />
    </form>
  );
}

export function useAsync<T>(load: () => Promise<T>, deps: unknown[]): {
  data: T | null; error: string | null; reload: () => void;
} {
  const [state, setState] = useState<{ data: T | null; error: string | null; n: number }>({ data: null, error: null, n: 0 });
  const [n, setN] = useState(0);
  useAsyncEffect(async (alive) => {
    try {
      const data = await load();
      if (alive()) setState({ data, error: null, n });
    } catch (e) {
      if (alive()) setState({ data: null, error: (e as Error).message, n });
    }
  }, [...deps, n]);
  return { data: state.data, error: state.error, reload: () => setN((x) => x + 1) };
}

export function useAsyncEffect(f: (alive: () => boolean) => Promise<void>, deps: unknown[]): void {
  useEffect(() => {
    let live = true;
    void f(() => live);
    return () => { live = false; };
    // eslint-disable-next-line react-hooks/exhaustive-deps
  }, deps);
}

export function when(t: number | null | undefined): string {
  return t ? new Date(t * 1000).toLocaleString() : '–';
}
