/**
 * Guided tours on the viewer page (docs/publish.md): author a tour by saving views as steps (each
 * the current camera, a title and Markdown text, optional language), save it to the project, and
 * play it here with the viewer's tour player (web/src/tour.ts: smooth moves, previous / next).
 * A step also keeps what the view shows (web/src/tour-state.ts): the section plane, the evidence
 * map, and the saved measurement shown, which the player shows again.
 * The server checks every tour (a step without a camera, an unknown language, a measurement deleted
 * since the step was added: refused, nothing saved). Authoring and deleting tours are the editors'
 * (`canEdit`); everyone with a role plays them.
 */

import { useEffect, useRef, useState } from 'react';

import { TourPanel, TourPlayer, type Tour, type TourStep } from '../../src/tour';
import { StepStateHost, captureState, type StepStateInput } from '../../src/tour-state';
import { api } from './api';
import { ErrorBox } from './components';
import type { Embedded } from './pages/ViewerPage';

declare global {
  interface Window {
    hnerfTour?: TourPlayer;
  }
}

/** " (section, evidence map, measurement)": what a new step will show besides its camera. */
function shows(st: StepStateInput): string {
  const parts = [st.section ? 'section' : '', st.overlay === 'evidence' ? 'evidence map' : '', st.measurement ? 'measurement' : ''];
  const list = parts.filter(Boolean);
  return list.length ? ` (${list.join(', ')})` : '';
}

export function Tours({ pid, embedded, box, canEdit = true }: {
  pid: string; embedded: Embedded; box: React.RefObject<HTMLDivElement | null>; canEdit?: boolean;
}) {
  const [tours, setTours] = useState<Tour[]>([]);
  const [title, setTitle] = useState('');
  const [lang, setLang] = useState('en');
  const [steps, setSteps] = useState<Array<Omit<TourStep, 'state'> & { state: StepStateInput }>>([]);
  const [stepTitle, setStepTitle] = useState('');
  const [stepText, setStepText] = useState('');
  const [stepImage, setStepImage] = useState('');
  const [error, setError] = useState<string | null>(null);
  const player = useRef<TourPlayer | null>(null);
  const panel = useRef<TourPanel | null>(null);

  const reload = () => api<Tour[]>(`/api/projects/${pid}/tours`).then(setTours).catch((e) => setError(e.message));
  useEffect(() => { void reload(); }, [pid]); // eslint-disable-line react-hooks/exhaustive-deps
  useEffect(() => {
    if (!box.current) return;
    const host = new StepStateHost(box.current, embedded.viewer, embedded.evidence);
    player.current = new TourPlayer(embedded.viewer, host);
    window.hnerfTour = player.current;
    return () => { player.current?.stop(); host.remove(); panel.current?.root.remove(); panel.current = null; };
  }, [embedded]); // eslint-disable-line react-hooks/exhaustive-deps

  const addStep = () => {
    if (!stepTitle.trim()) { setError('Give the step a title.'); return; }
    const shown = embedded.tools.measure?.result?.id ?? null; // only a saved measurement can be replayed
    setSteps([...steps, { title: stepTitle.trim(), text: stepText, camera: embedded.viewer.getCamera(),
      image: stepImage.trim() || null, state: captureState(embedded.viewer, embedded.evidence, shown) }]);
    setStepTitle('');
    setStepText('');
    setStepImage('');
    setError(null);
  };
  const save = async () => {
    try {
      await api(`/api/projects/${pid}/tours`, { method: 'POST', json: { title: title.trim(), lang, steps } });
      setSteps([]);
      setTitle('');
      setError(null);
      await reload();
    } catch (e) {
      setError((e as Error).message);
    }
  };
  const play = (t: Tour) => {
    const p = player.current;
    if (!p || !box.current) return;
    p.setTour(t);
    if (!panel.current) panel.current = new TourPanel(box.current, p);
    panel.current.show();
    void p.play();
  };
  const remove = async (t: Tour) => {
    await api(`/api/projects/${pid}/tours/${t.id}`, { method: 'DELETE' }).catch((e) => setError(e.message));
    await reload();
  };

  return (
    <section className="tours" aria-label="Guided tours">
      <h2>Guided tours ({tours.length})</h2>
      {error ? <ErrorBox message={error} /> : null}
      <ol className="tour-list">
        {tours.map((t) => (
          <li key={t.id}>
            <strong>{t.title}</strong> ({t.steps.length} steps, {t.lang}){' '}
            <button type="button" className="tour-play" onClick={() => play(t)}>Play</button>{' '}
            {canEdit ? <button type="button" onClick={() => void remove(t)}>Delete</button> : null}
          </li>
        ))}
      </ol>
      {canEdit ? <details>
        <summary>New tour</summary>
        <label>Tour title <input className="tour-title" value={title} onChange={(e) => setTitle(e.target.value)} /></label>
        <label>Language <input className="tour-lang" value={lang} size={6} onChange={(e) => setLang(e.target.value)} /></label>
        <p>Move the view, then add it as a step:</p>
        <label>Step title <input className="step-title" value={stepTitle} onChange={(e) => setStepTitle(e.target.value)} /></label>
        <label>Text (Markdown) <textarea className="step-text" value={stepText} onChange={(e) => setStepText(e.target.value)} /></label>
        <label>Image URL (optional) <input className="step-image" value={stepImage} onChange={(e) => setStepImage(e.target.value)} /></label>
        <button type="button" className="step-add" onClick={addStep}>Add this view as step {steps.length + 1}</button>
        <p className="muted">A step keeps the section plane, the evidence map and the saved measurement shown.</p>
        <ol className="step-list">{steps.map((s, i) => <li key={i}>{s.title}{shows(s.state)}</li>)}</ol>
        <button type="button" className="tour-save" disabled={!steps.length || !title.trim()} onClick={() => void save()}>
          Save tour ({steps.length} steps)
        </button>
      </details> : null}
    </section>
  );
}
