/**
 * The live job page: one bar for the job and one for its stage, each with fraction and ETA; the
 * stages with their times; the plan (what was chosen from the photos and the machine, and why);
 * loss and PSNR curves from the job's WebSocket; the preview at the capture's cameras beside their
 * photos; pause / resume / cancel; the capture report; at the end how good the result is (held-out
 * metrics, verdict, photos beside renders). When a job the page watched finishes, the viewer opens.
 */

import { useEffect, useRef, useState } from 'react';

import { api, evaluationOf, JobSocket, planOf, type Job, type Project, type SceneSummary, type SceneViews, type SocketStatus } from '../api';
import { CaptureReport } from '../CaptureReport';
import { Chart } from '../Chart';
import { ErrorBox, StateBadge } from '../components';
import { JobProgressPanel, PlanPanel, type TrainLive } from '../JobProgress';
import { PreviewPanel, type PreviewControls } from '../PreviewPanel';
import { Results } from '../Results';
import { canOf, type Can } from '../roles';
import { go } from '../router';

interface Live extends TrainLive {
  renderShare: number | null;
  renderShareTotal: number | null;
}

/** The trainer's held-out check at the end of a training stage (``held_out`` event). */
interface HeldOutCheck {
  step: number;
  stage: number;
  continuous: number | null;
  binary: number | null;
  views: number;
}

const ADVICE: Record<string, string> = {
  process: 'The photos could not be posed. Take more photos with more overlap (each part of the object in three or more), then upload them to a new project.',
  train: 'Training stopped with an error. Resume the job; if it fails again, start the processing again with the "tiny" preset or a larger downscale.',
  bake: 'Baking failed. Resume the job, or start the processing again with fewer bake views.',
  evaluate: 'The evaluation failed; the model itself is ready: open the viewer.',
  render: 'The video could not be rendered. Open the viewer and render a video from there.',
};
const OPEN_VIEWER_SECONDS = 4;
const LIVE_MS = 1000;

export function JobPage({ jid }: { jid: string }) {
  const [job, setJob] = useState<Job | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [status, setStatus] = useState<SocketStatus>('connecting');
  const [live, setLive] = useState<Live>({ step: 0, totalSteps: 0, elapsed: null, budget: null, trainStage: '', renderShare: null, renderShareTotal: null });
  const [version, setVersion] = useState(0);
  const curves = useRef({ ls: [] as number[], loss: [] as number[], ps: [] as number[], psnr: [] as number[] });
  const sock = useRef<JobSocket | null>(null);
  const [frame, setFrame] = useState<{ url: string; ev: Record<string, unknown> | null; n: number } | null>(null);
  const controls = useRef<PreviewControls | null>(null);
  const [notice, setNotice] = useState<string | null>(null);
  const [heldOut, setHeldOut] = useState<HeldOutCheck | null>(null);
  const [opening, setOpening] = useState<number | null>(null); // seconds until the viewer opens
  const sawActive = useRef(false);
  // pause / resume / cancel are the editors' (the `edit` level): a viewer watches. Until the
  // project says the caller's role, none is shown (rather than flashing them at a viewer).
  const [can, setCan] = useState<Can>({ role: null, edit: false, own: false });
  useEffect(() => {
    if (!job?.project_id) return;
    api<Project>(`/api/projects/${job.project_id}`).then((p) => setCan(canOf(p.you))).catch(() => setCan(canOf(undefined)));
  }, [job?.project_id]);

  const reload = () => api<Job>(`/api/jobs/${jid}`).then(setJob).catch(() => {});
  useEffect(() => {
    const s = new JobSocket(jid);
    sock.current = s;
    let frames = 0;
    // Live training events come several times a second; the page (charts, bars, the whole job view)
    // re-renders at most every LIVE_MS with the latest of them, so that a browser on the same
    // machine leaves the CPU to the training it watches (issue 29).
    const latest: { progress?: Job['progress']; live?: (l: Live) => Live; curves?: boolean } = {};
    let timer: number | undefined;
    const flush = () => {
      timer = undefined;
      const { progress, live: update, curves: grew } = latest;
      latest.progress = undefined; latest.live = undefined; latest.curves = undefined;
      if (progress) setJob((j) => (j ? { ...j, progress } : j));
      if (update) setLive(update);
      if (grew) setVersion((v) => v + 1);
    };
    const schedule = () => { if (timer === undefined) timer = window.setTimeout(flush, LIVE_MS); };
    s.onStatus = setStatus;
    s.onOpen = () => controls.current?.requestNow();
    s.onEvent = (ev) => {
      const t = ev.type;
      if (t === 'job') {
        const j = ev as unknown as Job;
        // only a job that was queued or running when the page opened (not history replayed) opens the viewer
        if (j.state === 'running' || j.state === 'queued') sawActive.current = true;
        setJob(j);
      } else if (t === 'state') {
        setJob((j) => (j ? { ...j, state: ev.state as Job['state'], error: (ev.error as string) ?? j.error } : j));
        if (ev.state !== 'running') void reload();
      } else if (t === 'job_progress') {
        const { type: _t, seq: _s, time: _time, ...progress } = ev;
        latest.progress = progress as Job['progress'];
        schedule();
      } else if (t === 'plan') {
        setJob((j) => (j ? { ...j, result: { ...(j.result ?? {}), plan: ev.plan as never } } : j));
      } else if (t === 'stage') {
        void reload(); // the stage before it finished: its result (and artifacts) are in the job now
      } else if (t === 'error' && typeof ev.message === 'string') {
        setError(ev.message);
      } else if (t === 'held_out') {
        setHeldOut(ev as unknown as HeldOutCheck);
      } else if (t === 'train_stage') {
        setLive((l) => ({ ...l, trainStage: String(ev.description ?? ev.stage ?? '') }));
      } else if (t === 'started') {
        setLive((l) => ({ ...l, budget: typeof ev.budget_seconds === 'number' ? ev.budget_seconds : l.budget }));
      } else if (t === 'progress' || t === 'preview') {
        const c = curves.current;
        if (t === 'progress' && typeof ev.step === 'number') {
          if (typeof ev.loss === 'number') { c.ls.push(ev.step); c.loss.push(ev.loss); }
          if (typeof ev.psnr === 'number') { c.ps.push(ev.step); c.psnr.push(ev.psnr); }
          latest.curves = true;
        }
        const prev = latest.live; // updates not yet shown apply first, in order
        latest.live = (l0) => { const l = prev ? prev(l0) : l0; return {
          ...l,
          step: typeof ev.step === 'number' ? ev.step : l.step,
          totalSteps: typeof ev.total_steps === 'number' ? ev.total_steps : l.totalSteps,
          elapsed: typeof ev.elapsed === 'number' ? ev.elapsed : l.elapsed,
          budget: typeof ev.budget_seconds === 'number' ? ev.budget_seconds : l.budget,
          renderShare: typeof ev.render_share === 'number' ? ev.render_share : l.renderShare,
          renderShareTotal: typeof ev.render_share_total === 'number' ? ev.render_share_total : l.renderShareTotal,
        }; };
        schedule();
      }
    };
    s.onFrame = (png, ev) => {
      frames++;
      const url = URL.createObjectURL(png);
      setFrame((old) => {
        if (old) URL.revokeObjectURL(old.url);
        return { url, ev, n: frames };
      });
      controls.current?.frameArrived();
    };
    s.connect();
    (window as unknown as { hnerfJobSocket: JobSocket }).hnerfJobSocket = s;
    return () => { window.clearTimeout(timer); s.close(); };
  }, [jid]); // eslint-disable-line react-hooks/exhaustive-deps

  // the processed scene: sparse points and cameras (the report's point view), and its views (the preview's cameras)
  const [scene, setScene] = useState<SceneSummary | null>(null);
  const [views, setViews] = useState<SceneViews | null>(null);
  const [tries, setTries] = useState(0);
  const pidOf = job?.project_id;
  const captured = Boolean(job?.artifacts.capture_report) || Boolean(job?.result?.stages?.process);
  useEffect(() => {
    if (!pidOf || !captured || (scene && views) || tries > 5) return;
    let alive = true;
    let t: number | undefined;
    Promise.all([api<SceneSummary>(`/api/projects/${pidOf}/scene`), api<SceneViews>(`/api/projects/${pidOf}/views`)])
      .then(([s, v]) => { if (alive) { setScene(s); setViews(v); } })
      .catch(() => { if (alive) t = window.setTimeout(() => setTries((n) => n + 1), 3000); });
    return () => { alive = false; window.clearTimeout(t); };
  }, [pidOf, captured, scene, views, tries]);

  // a job this page watched has finished with a model: open the viewer (after a short notice)
  useEffect(() => {
    if (!job || job.state !== 'done' || !sawActive.current || !job.artifacts.asset) return;
    setOpening(OPEN_VIEWER_SECONDS);
    const t = window.setInterval(() => setOpening((s) => (s === null ? null : s - 1)), 1000);
    return () => window.clearInterval(t);
  }, [job?.state, job?.artifacts.asset]); // eslint-disable-line react-hooks/exhaustive-deps
  useEffect(() => {
    if (opening !== null && opening <= 0 && job) go(`/projects/${job.project_id}/viewer`);
  }, [opening, job]);

  const act = async (what: 'cancel' | 'pause' | 'resume') => {
    try {
      setJob(await api<Job>(`/api/jobs/${jid}/${what}`, { method: 'POST' }));
      if (what === 'resume') sawActive.current = true;
      setNotice({
        cancel: 'Cancelling: training saves a checkpoint and stops within a few seconds.',
        pause: 'Pausing: training saves a checkpoint and stops within a few seconds; Resume continues from it.',
        resume: 'Resumed: the job is queued and continues where it stopped.',
      }[what]);
    } catch (e) {
      setNotice((e as Error).message);
    }
  };

  if (!job) {
    return (
      <section>
        <h1 tabIndex={-1}>Job</h1>
        <ErrorBox message={error} advice="Check the link, or open the job from its project." />
        {!error ? <p role="status">Connecting to the job… ({status})</p> : null}
      </section>
    );
  }
  const c = curves.current;
  const p = job.progress ?? {};
  const active = job.state === 'queued' || job.state === 'running';
  const resumable = job.state === 'paused' || job.state === 'cancelled' || job.state === 'failed';
  const evaluation = evaluationOf(job);
  // the training stage's result says when the last stage lost on the held-out photos (keep_better_model)
  const kept = (job.result?.stages?.train?.kept ?? null) as { kept_psnr: number; last_psnr: number; views: number } | null;
  const failedStage = (p.stage_name ?? p.stage ?? job.kind).split(':')[0];
  return (
    <section className="job-page">
      <div className="row spread">
        <h1 tabIndex={-1}>{job.kind === 'pipeline' ? 'Processing' : `${job.kind} job`} <StateBadge state={job.state} /></h1>
        <div className="row">
          <a href={`#/projects/${job.project_id}`}>Project</a>
          <span className={`conn conn-${status}`} role="status" aria-live="polite">
            {status === 'open' ? 'live' : status === 'reconnecting' ? 'connection lost: reconnecting…' : status}
          </span>
          {active && can.edit ? <button onClick={() => void act('pause')}>Pause</button> : null}
          {resumable && can.edit ? <button className="primary" onClick={() => void act('resume')}>Resume</button> : null}
          {(active || job.state === 'paused') && can.edit ? <button className="danger" onClick={() => void act('cancel')}>Cancel job</button> : null}
        </div>
      </div>
      {notice ? <p role="status">{notice}</p> : null}
      <JobProgressPanel job={job} live={live} />
      {job.state === 'failed' ? (
        <ErrorBox message={`The job failed${p.stage ? ` during ${p.stage}` : ''}: ${job.error ?? 'no reason given'}`}
                  advice={ADVICE[failedStage] ?? 'Resume the job, or start it again from the project page.'} />
      ) : null}
      {job.state === 'paused' ? <p className="notice" role="status">Paused{p.step ? ` at training step ${p.step}` : ''}: its checkpoint is saved. Resume continues from there.</p> : null}
      {job.state === 'cancelled' ? <p className="notice">The job was cancelled. Resume it, or start again from the <a href={`#/projects/${job.project_id}/upload`}>upload page</a>.</p> : null}
      {job.state === 'done' ? (
        <div className="notice done" role="status">
          Done. {job.artifacts.asset ? <a className="button primary" href={`#/projects/${job.project_id}/viewer`}>Open the viewer</a> : null}
          {job.artifacts.video ? <> <a className="button" href={job.artifacts.video} download>Download the video (MP4)</a></> : null}
          {job.result?.video_job ? <> <a href={`#/jobs/${job.result.video_job}`} data-testid="video-job">The orbit video is
            rendering as its own job</a> (its progress is on the <a href={`#/projects/${job.project_id}`}>project page</a>).</> : null}
          {opening !== null && opening > 0 ? <> <span data-testid="opening">Opening the viewer in {opening} s…</span>{' '}
            <button onClick={() => setOpening(null)}>Stay here</button></> : null}
        </div>
      ) : null}
      <ErrorBox message={error} />
      {heldOut && !evaluation ? (
        <p className="notice small" data-testid="held-out-now">
          Held-out PSNR at step {heldOut.step} (the end of training stage {heldOut.stage}), on {heldOut.views} photo{heldOut.views === 1 ? '' : 's'} the
          model never trains on: <strong>{heldOut.binary == null ? '–' : `${heldOut.binary.toFixed(2)} dB`}</strong> for the
          model that ships{heldOut.continuous == null ? '' : ` (${heldOut.continuous.toFixed(2)} dB before binarisation)`}.
        </p>
      ) : null}
      {kept ? (
        <p className="notice small" data-testid="model-kept">
          The last training stage (binary fine-tuning) lost on the {kept.views} held-out photo{kept.views === 1 ? '' : 's'}:
          {' '}{kept.last_psnr.toFixed(2)} dB against {kept.kept_psnr.toFixed(2)} dB when it began, so the model as it
          began is the one baked and shipped.
        </p>
      ) : null}
      <Results evaluation={evaluation} jobId={job.id} />
      <PlanPanel plan={planOf(job)} />
      {active || c.ls.length > 0 || frame !== null ? <div className="live">
        <div className="curves">
          <Chart title="Loss" xs={c.ls} ys={c.loss} version={version} color="#f96" />
          <Chart title="Training PSNR (on the photos it trains on)" xs={c.ps} ys={c.psnr} version={version} color="#6cf" unit="dB" />
        </div>
        <PreviewPanel ref={controls} socket={sock} frame={frame} active={active} pid={job.project_id}
                      renderShare={live.renderShare} renderShareTotal={live.renderShareTotal} scene={scene} views={views} />
      </div> : null}
      {job.artifacts.capture_report ? <CaptureReport url={job.artifacts.capture_report} pid={job.project_id} scene={scene} /> : null}
    </section>
  );
}
