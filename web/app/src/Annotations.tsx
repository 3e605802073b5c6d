/**
 * Annotations on the model: "Place a hotspot", then a click on the model takes the 3D point under
 * the cursor (the G-buffer's distance); a title and text; the list with fly-to, edit and delete.
 * Markers follow the model on screen. Everything is saved through the API at once. Placing, editing
 * and deleting are the editors' (`canEdit`); everyone with a role reads them and flies to them.
 */

import { useEffect, useRef, useState, type FormEvent, type RefObject } from 'react';
import { createPortal } from 'react-dom';
import * as THREE from 'three';

import { api, type Annotation } from './api';
import { ErrorBox } from './components';
import type { Embedded } from './pages/ViewerPage';

interface Draft {
  id: string | null;
  title: string;
  text: string;
  anchor: [number, number, number];
  camera: { c2w: number[]; fovY: number } | null;
}

export function Annotations({ pid, embedded, box, canEdit = true }: {
  pid: string; embedded: Embedded; box: RefObject<HTMLDivElement | null>; canEdit?: boolean;
}) {
  const [notes, setNotes] = useState<Annotation[]>([]);
  const [placing, setPlacing] = useState(false);
  const [draft, setDraft] = useState<Draft | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [hint, setHint] = useState('');
  const markers = useRef<HTMLDivElement>(null);
  const notesRef = useRef(notes);
  notesRef.current = notes;
  const titleInput = useRef<HTMLInputElement>(null);

  const reload = () => api<Annotation[]>(`/api/projects/${pid}/annotations`).then(setNotes).catch((e) => setError(e.message));
  useEffect(() => { void reload(); }, [pid]); // eslint-disable-line react-hooks/exhaustive-deps
  useEffect(() => { if (draft) titleInput.current?.focus(); }, [draft?.id, draft?.anchor]); // eslint-disable-line react-hooks/exhaustive-deps

  // markers: project each anchor after every frame
  useEffect(() => {
    const v = embedded.viewer;
    const update = () => {
      const layer = markers.current;
      if (!layer) return;
      const w = v.canvas.clientWidth;
      const h = v.canvas.clientHeight;
      const kids = Array.from(layer.children) as HTMLElement[];
      notesRef.current.forEach((a, i) => {
        const el = kids[i];
        if (!el) return;
        const p = new THREE.Vector3(...a.anchor).project(v.viewCamera);
        const visible = p.z > -1 && p.z < 1 && Math.abs(p.x) <= 1 && Math.abs(p.y) <= 1;
        el.style.display = visible ? '' : 'none';
        el.style.transform = `translate(${((p.x + 1) / 2) * w}px, ${((1 - p.y) / 2) * h}px)`;
      });
    };
    v.afterFrame.push(update);
    return () => { const i = v.afterFrame.indexOf(update); if (i >= 0) v.afterFrame.splice(i, 1); };
  }, [embedded]);

  // placing: a click (not a drag) on the canvas
  useEffect(() => {
    if (!placing) return;
    const canvas = embedded.viewer.canvas;
    let down: { x: number; y: number } | null = null;
    const onDown = (e: PointerEvent) => { down = { x: e.clientX, y: e.clientY }; };
    const onUp = (e: PointerEvent) => {
      if (!down || Math.hypot(e.clientX - down.x, e.clientY - down.y) > 4) return;
      const r = canvas.getBoundingClientRect();
      const anchor = embedded.pick(e.clientX - r.left, e.clientY - r.top);
      if (!anchor) {
        setHint('That is the background: click on the model itself.');
        return;
      }
      setPlacing(false);
      setHint('');
      setDraft({ id: null, title: '', text: '', anchor, camera: embedded.viewer.getCamera() });
    };
    canvas.addEventListener('pointerdown', onDown);
    canvas.addEventListener('pointerup', onUp);
    canvas.style.cursor = 'crosshair';
    return () => {
      canvas.removeEventListener('pointerdown', onDown);
      canvas.removeEventListener('pointerup', onUp);
      canvas.style.cursor = '';
    };
  }, [placing, embedded]);

  const save = async (e: FormEvent) => {
    e.preventDefault();
    if (!draft) return;
    const body = { title: draft.title, text: draft.text, anchor: draft.anchor, camera: draft.camera };
    try {
      if (draft.id) await api(`/api/projects/${pid}/annotations/${draft.id}`, { method: 'PUT', json: body });
      else await api(`/api/projects/${pid}/annotations`, { method: 'POST', json: body });
      setDraft(null);
      setError(null);
      await reload();
    } catch (err) {
      setError((err as Error).message);
    }
  };
  const remove = async (a: Annotation) => {
    try {
      await api(`/api/projects/${pid}/annotations/${a.id}`, { method: 'DELETE' });
      await reload();
    } catch (err) {
      setError((err as Error).message);
    }
  };
  const fly = (a: Annotation) => {
    if (a.camera && Array.isArray(a.camera.c2w)) embedded.viewer.setCamera(a.camera);
  };

  return (
    <section className="annotations" aria-labelledby="notes-title">
      <MarkerLayer box={box} notes={notes} layerRef={markers} onFly={fly} />
      <h2 id="notes-title">Annotations</h2>
      {canEdit ? (
        <button aria-pressed={placing} onClick={() => { setPlacing(!placing); setHint(placing ? '' : 'Click on the model where the note belongs.'); }}>
          {placing ? 'Cancel placing' : 'Place a hotspot'}
        </button>
      ) : null}
      <p className="muted small" role="status">{hint}</p>
      {draft ? (
        <form className="note-form" onSubmit={save} aria-label={draft.id ? 'Edit the annotation' : 'New annotation'}>
          <label><span>Title</span><input ref={titleInput} name="note-title" required value={draft.title}
                                          onChange={(e) => setDraft({ ...draft, title: e.target.value })} /></label>
          <label><span>Text</span><textarea name="note-text" rows={3} value={draft.text}
                                            onChange={(e) => setDraft({ ...draft, text: e.target.value })} /></label>
          <p className="muted small">at ({draft.anchor.map((x) => x.toFixed(3)).join(', ')})</p>
          <div className="row"><button type="submit" className="primary">Save annotation</button>
            <button type="button" onClick={() => setDraft(null)}>Cancel</button></div>
        </form>
      ) : null}
      <ErrorBox message={error} />
      {notes.length === 0 ? <p className="muted">No annotations yet.</p> : (
        <ol className="note-list">
          {notes.map((a) => (
            <li key={a.id} className="note">
              <strong className="note-title">{a.title}</strong>
              {a.text ? <p>{a.text}</p> : null}
              <div className="row">
                <button onClick={() => fly(a)} disabled={!a.camera} aria-label={`Fly to ${a.title}`}>Fly to</button>
                {canEdit ? <>
                  <button onClick={() => setDraft({ id: a.id, title: a.title, text: a.text, anchor: a.anchor, camera: a.camera ?? null })}
                          aria-label={`Edit ${a.title}`}>Edit</button>
                  <button className="danger" onClick={() => void remove(a)} aria-label={`Delete ${a.title}`}>Delete</button>
                </> : null}
              </div>
            </li>
          ))}
        </ol>
      )}
    </section>
  );
}

/** The hotspot markers, drawn inside the viewer's box (a portal) so they sit on the canvas. */
function MarkerLayer({ box, notes, layerRef, onFly }: {
  box: RefObject<HTMLDivElement | null>; notes: Annotation[]; layerRef: RefObject<HTMLDivElement | null>;
  onFly: (a: Annotation) => void;
}) {
  if (!box.current) return null;
  return createPortal(
    <div ref={layerRef} className="markers">
      {notes.map((a, i) => (
        <button key={a.id} className="marker" title={a.title} aria-label={`Hotspot ${i + 1}: ${a.title}`} onClick={() => onFly(a)}>
          {i + 1}
        </button>
      ))}
    </div>, box.current);
}
