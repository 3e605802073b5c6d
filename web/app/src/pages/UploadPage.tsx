/**
 * Upload and process: drop or pick photos, one video or a zip; each file goes up in its own
 * request (so each has its own progress bar and, when the server refuses it, the server's message
 * beside it); then "Process" starts a pipeline job with the chosen options.
 */

import { useRef, useState, type DragEvent, type FormEvent } from 'react';

import { api, thumbnailUrl, uploadFile, type Job, type Project, type UploadRow } from '../api';
import { Bar, ErrorBox, useAsync } from '../components';
import { canOf, roleNote } from '../roles';
import { go } from '../router';

interface Item {
  key: number;
  file: File;
  progress: number;
  status: 'waiting' | 'uploading' | 'done' | 'error';
  message: string;
}

const PARALLEL = 2;
let nextKey = 1;

export function UploadPage({ pid }: { pid: string }) {
  const stored = useAsync(() => api<{ files: UploadRow[] }>(`/api/projects/${pid}/uploads`), [pid]);
  const project = useAsync(() => api<Project>(`/api/projects/${pid}`), [pid]);
  const [items, setItems] = useState<Item[]>([]);
  const [over, setOver] = useState(false);
  const picker = useRef<HTMLInputElement>(null);
  const itemsRef = useRef<Item[]>([]);
  const running = useRef(0);

  const update = (key: number, patch: Partial<Item>) => {
    itemsRef.current = itemsRef.current.map((it) => (it.key === key ? { ...it, ...patch } : it));
    setItems(itemsRef.current);
  };

  const pump = () => {
    while (running.current < PARALLEL) {
      const it = itemsRef.current.find((x) => x.status === 'waiting');
      if (!it) break;
      running.current++;
      update(it.key, { status: 'uploading' });
      uploadFile(pid, it.file, (f) => update(it.key, { progress: f })).done
        .then(() => update(it.key, { status: 'done', progress: 1, message: 'uploaded' }))
        .catch((e: Error) => update(it.key, { status: 'error', message: e.message }))
        .finally(() => {
          running.current--;
          if (!itemsRef.current.some((x) => x.status === 'waiting' || x.status === 'uploading')) {
            stored.reload();
            project.reload();
          }
          pump();
        });
    }
  };

  const add = (files: FileList | null) => {
    if (!files || !files.length) return;
    const fresh = Array.from(files).map((file): Item => ({ key: nextKey++, file, progress: 0, status: 'waiting', message: '' }));
    itemsRef.current = [...itemsRef.current, ...fresh];
    setItems(itemsRef.current);
    pump();
  };

  const onDrop = (e: DragEvent) => {
    e.preventDefault();
    setOver(false);
    add(e.dataTransfer.files);
  };

  const busy = items.some((x) => x.status === 'waiting' || x.status === 'uploading');
  const count = stored.data?.files.length ?? 0;
  // uploading and processing are the editors' (the `edit` level): a viewer sees what is stored;
  // nothing of either until the project says the caller's role (no form flashed at a viewer)
  const can = project.data ? canOf(project.data.you) : project.error ? canOf(undefined) : null;
  return (
    <section>
      <h1 tabIndex={-1}>Upload and process</h1>
      <p><a href={`#/projects/${pid}`}>Back to the project</a></p>
      {can && !can.edit ? <p className="role-note">{roleNote(can)} Only its editors and owners upload and process.</p> : null}
      {can?.edit ? <div className={`dropzone${over ? ' over' : ''}`}
           onDragOver={(e) => { e.preventDefault(); setOver(true); }}
           onDragLeave={() => setOver(false)} onDrop={onDrop}>
        <p>Drop photos (JPEG, PNG), one video or a zip here, or</p>
        <button type="button" onClick={() => picker.current?.click()}>Choose files…</button>
        <input ref={picker} id="file-picker" className="sr-only" type="file" multiple aria-label="Choose files to upload"
               accept="image/*,video/*,.zip,application/zip"
               onChange={(e) => { add(e.target.files); e.target.value = ''; }} />
      </div> : null}
      {items.length ? (
        <ul className="uploads" aria-label="Files being uploaded">
          {items.map((it) => (
            <li key={it.key} className={`upload upload-${it.status}`} data-name={it.file.name}>
              <span className="name">{it.file.name}</span>
              <span className="size muted">{(it.file.size / 1e6).toFixed(2)} MB</span>
              <Bar fraction={it.progress} label={`upload of ${it.file.name}`} />
              <span className={`upload-message${it.status === 'error' ? ' error-text' : ''}`}
                    role={it.status === 'error' ? 'alert' : undefined}>
                {it.status === 'error' ? it.message : it.status === 'done' ? 'uploaded' : it.status}
              </span>
            </li>
          ))}
        </ul>
      ) : null}
      <p className="muted" role="status" data-uploaded={count}>
        {stored.data ? `${count} file${count === 1 ? '' : 's'} stored in this project` : 'Loading…'}
        {stored.data && count ? ` (${summarise(stored.data.files)})` : ''}
      </p>
      {stored.data && count ? (
        <ul className="gallery" aria-label="Stored photos">
          {stored.data.files.filter((f) => f.kind === 'image').slice(0, 48).map((f) => (
            <li key={f.id}><img src={thumbnailUrl(pid, f.id, 96)} alt={f.name} title={f.name} loading="lazy" /></li>
          ))}
        </ul>
      ) : null}
      {can?.edit ? <ProcessForm pid={pid} disabled={busy || count === 0} newPhotos={project.data?.new_photos ?? null} /> : null}
    </section>
  );
}

function summarise(files: UploadRow[]): string {
  const by: Record<string, number> = {};
  for (const f of files) by[f.kind] = (by[f.kind] ?? 0) + 1;
  return Object.entries(by).map(([k, n]) => `${n} ${k}${n === 1 ? '' : 's'}`).join(', ');
}

interface Field { name: string; label: string; initial: string; hint: string; min?: number; max?: number }

/** The form's fields. Empty means "chosen from the photos and this machine" (the job page says what
 *  was chosen and why); only the time budget is the one most users touch. */
const MAIN: Field[] = [
  { name: 'budget', label: 'Time budget (minutes)', initial: '', hint: 'about how long the whole job may take (empty: from the number of photos, about 10 minutes for 10)', min: 1, max: 1440 },
];
const ADVANCED: Field[] = [
  { name: 'minutes', label: 'Training minutes', initial: '', hint: 'empty: what the budget leaves', min: 0.1, max: 1440 },
  { name: 'steps', label: 'Training steps', initial: '', hint: 'empty: the budget decides', min: 1 },
  { name: 'downscale', label: 'Training downscale', initial: '', hint: 'empty: from the image size and the preset', min: 1, max: 64 },
  { name: 'max_size', label: 'Capture image size (px)', initial: '', hint: 'longest side for the camera poses (empty: what fits the budget)', min: 64, max: 8192 },
  { name: 'max_features', label: 'Features per photo', initial: '', hint: 'SfM features (empty: what fits the budget)', min: 256, max: 65536 },
  { name: 'holdout', label: 'Hold out every N-th photo', initial: '8', hint: 'photos kept out of training to check the model (0: none)', min: 0, max: 100 },
  { name: 'frames', label: 'Video frames', initial: '', hint: 'frames kept from a video (empty: automatic)', min: 3, max: 10000 },
  { name: 'bake_views', label: 'Bake views', initial: '', hint: 'extra views for the bake (fewer bake faster)', min: 0, max: 1024 },
  { name: 'video_size', label: 'Video size (px)', initial: '256', hint: 'the orbit video made at the end', min: 16, max: 4096 },
];
const FIELDS = [...MAIN, ...ADVANCED];

function NumberField({ f, value, onChange }: { f: Field; value: string; onChange: (v: string) => void }) {
  return (
    <div className="field">
      <label><span>{f.label}</span>
        <input name={f.name} type="number" min={f.min} max={f.max} step="any" value={value}
               placeholder={f.initial === '' ? 'auto' : undefined} aria-describedby={`hint-${f.name}`}
               onChange={(e) => onChange(e.target.value)} />
      </label>
      <small id={`hint-${f.name}`} className="muted">{f.hint}</small>
    </div>
  );
}

function ProcessForm({ pid, disabled, newPhotos }: { pid: string; disabled: boolean; newPhotos: number | null }) {
  const [preset, setPreset] = useState('');
  const [addPhotos, setAddPhotos] = useState(true);
  const adding = newPhotos !== null && newPhotos > 0 && addPhotos;
  const [trainOnAll, setTrainOnAll] = useState(false);
  const [values, setValues] = useState<Record<string, string>>(Object.fromEntries(FIELDS.map((f) => [f.name, f.initial])));
  const [error, setError] = useState<string | null>(null);
  const submit = async (e: FormEvent) => {
    e.preventDefault();
    setError(null);
    const body: Record<string, unknown> = { kind: 'pipeline' };
    if (preset) body.preset = preset;
    if (trainOnAll) body.train_on_all = true;
    if (adding) body.add_photos = true;
    for (const f of FIELDS) if (values[f.name] !== '') body[f.name] = Number(values[f.name]);
    try {
      const job = await api<Job>(`/api/projects/${pid}/jobs`, { method: 'POST', json: body });
      go(`/jobs/${job.id}`);
    } catch (err) {
      setError((err as Error).message);
    }
  };
  const set = (name: string) => (v: string) => setValues({ ...values, [name]: v });
  return (
    <form className="process" onSubmit={submit} aria-labelledby="process-title">
      <h2 id="process-title">Process</h2>
      <p className="muted">Capture (camera poses) → training → bake → a check on held-out photos → an orbit video,
        as one job. Everything left empty is chosen from the photos and this machine; the job page says what and why.</p>
      {newPhotos !== null && newPhotos > 0 ? (
        <label className="inline add-photos">
          <input type="checkbox" name="add_photos" checked={addPhotos} onChange={(e) => setAddPhotos(e.target.checked)} />
          Add the {newPhotos} new photo{newPhotos === 1 ? '' : 's'} to the last capture: same coordinates (annotations and
          measurements stay put), training goes on from the last model, and the last model stays until the new one is
          better on the held-out photos. Unticked: everything from scratch.
        </label>
      ) : null}
      <div className="grid">
        {MAIN.map((f) => <NumberField key={f.name} f={f} value={values[f.name]} onChange={set(f.name)} />)}
      </div>
      <details className="advanced">
        <summary>Advanced settings</summary>
        <div className="grid">
          <label><span>Preset</span>
            <select name="preset" value={preset} onChange={(e) => setPreset(e.target.value)}>
              <option value="">auto (fast on a CPU, quality on a GPU)</option>
              <option value="tiny">tiny (a quick look)</option>
              <option value="fast">fast</option>
              <option value="quality">quality</option>
            </select>
          </label>
          {ADVANCED.map((f) => <NumberField key={f.name} f={f} value={values[f.name]} onChange={set(f.name)} />)}
          <label className="inline"><input type="checkbox" name="train_on_all" checked={trainOnAll}
                                           onChange={(e) => setTrainOnAll(e.target.checked)} />
            Train the final model on every photo (the check is then not on unseen views)</label>
        </div>
      </details>
      <button type="submit" className="primary" disabled={disabled}>Process</button>
      {disabled ? <span className="muted"> (upload files first, and wait for them to finish)</span> : null}
      <ErrorBox message={error} />
    </form>
  );
}
