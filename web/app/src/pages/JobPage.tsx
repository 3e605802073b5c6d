/**
 * The live job page (the paper's visual training module): stage, step, ETA, loss and PSNR
 * curves from the job's WebSocket, the preview streamed from the worker (drag to orbit), its
 * controls, the train : render ratio with the achieved share, cancel; then bake and video
 * progress, and the way on to the viewer. A lost connection reconnects by itself.
 */

import { useEffect, useRef, useState } from 'react';

import { api, formatEta, JobSocket, type Job, type SceneSummary, type SocketStatus } from '../api';
import { Chart } from '../Chart';
import { Bar, ErrorBox, StateBadge } from '../components';
import { CaptureReport } from '../CaptureReport';
import { PreviewPanel, type PreviewControls } from '../PreviewPanel';

interface Live {
  step: number;
  totalSteps: number;
  eta: number | null;
  trainStage: string;
  renderShare: number | null;
  renderShareTotal: number | null;
}

const ADVICE: Record<string, string> = {
  process: 'The photos could not be posed. Take more photos with more overlap (each part of the object in three or more), then upload them to a new project.',
  train: 'Training stopped with an error. Start the processing again; if it fails again, try the "tiny" preset or a larger downscale.',
  bake: 'Baking failed. Start the processing again with fewer bake views.',
  render: 'The video could not be rendered. Open the viewer and render a video from there.',
};

export function JobPage({ jid }: { jid: string }) {
  const [job, setJob] = useState<Job | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [status, setStatus] = useState<SocketStatus>('connecting');
  const [live, setLive] = useState<Live>({ step: 0, totalSteps: 0, eta: null, trainStage: '', renderShare: null, renderShareTotal: null });
  const [version, setVersion] = useState(0);
  const curves = useRef({ ls: [] as number[], loss: [] as number[], ps: [] as number[], psnr: [] as number[] });
  const sock = useRef<JobSocket | null>(null);
  const [frame, setFrame] = useState<{ url: string; ev: Record<string, unknown> | null; n: number } | null>(null);
  const controls = useRef<PreviewControls | null>(null);
  const [cancelMsg, setCancelMsg] = useState<string | null>(null);

  useEffect(() => {
    const s = new JobSocket(jid);
    sock.current = s;
    let frames = 0;
    s.onStatus = setStatus;
    s.onOpen = () => controls.current?.requestNow();
    s.onEvent = (ev) => {
      const t = ev.type;
      if (t === 'job') {
        setJob(ev as unknown as Job);
      } else if (t === 'state') {
        setJob((j) => (j ? { ...j, state: ev.state as Job['state'], error: (ev.error as string) ?? j.error } : j));
        if (ev.state === 'done' || ev.state === 'failed' || ev.state === 'cancelled') {
          void api<Job>(`/api/jobs/${jid}`).then(setJob).catch(() => {});
        }
      } else if (t === 'job_progress') {
        setJob((j) => (j ? { ...j, progress: { fraction: ev.fraction as number, stage: ev.stage as string, step: ev.step as number, eta: ev.eta as number } } : j));
      } else if (t === 'error' && typeof ev.message === 'string') {
        setError(ev.message);
      } else if (t === 'train_stage') {
        setLive((l) => ({ ...l, trainStage: String(ev.description ?? ev.stage ?? '') }));
      } else if (t === 'progress' || t === 'preview') {
        const c = curves.current;
        if (t === 'progress' && typeof ev.step === 'number') {
          if (typeof ev.loss === 'number') { c.ls.push(ev.step); c.loss.push(ev.loss); }
          if (typeof ev.psnr === 'number') { c.ps.push(ev.step); c.psnr.push(ev.psnr); }
          setVersion((v) => v + 1);
        }
        setLive((l) => ({
          step: typeof ev.step === 'number' ? ev.step : l.step,
          totalSteps: typeof ev.total_steps === 'number' ? ev.total_steps : l.totalSteps,
          eta: t === 'progress' ? (ev.eta as number | null) : l.eta,
          trainStage: l.trainStage,
          renderShare: typeof ev.render_share === 'number' ? ev.render_share : l.renderShare,
          renderShareTotal: typeof ev.render_share_total === 'number' ? ev.render_share_total : l.renderShareTotal,
        }));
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
    return () => s.close();
  }, [jid]);

  // the processed scene (sparse points, cameras): for the report's point view and the first preview camera
  const [scene, setScene] = useState<SceneSummary | null>(null);
  const [tries, setTries] = useState(0);
  const pidOf = job?.project_id;
  const stageNow = job?.progress?.stage ?? 'process'; // "process: features", "train", ...
  const captured = Boolean(job?.artifacts.capture_report) || !stageNow.startsWith('process');
  useEffect(() => {
    if (!pidOf || !captured || scene || tries > 5) return;
    let alive = true;
    let t: number | undefined;
    api<SceneSummary>(`/api/projects/${pidOf}/scene`)
      .then((s) => { if (alive) setScene(s); })
      .catch(() => { if (alive) t = window.setTimeout(() => setTries((n) => n + 1), 3000); });
    return () => { alive = false; window.clearTimeout(t); };
  }, [pidOf, captured, scene, tries]);

  const cancel = async () => {
    try {
      setJob(await api<Job>(`/api/jobs/${jid}/cancel`, { method: 'POST' }));
      setCancelMsg('Cancelling: training saves a checkpoint and stops within a few seconds.');
    } catch (e) {
      setCancelMsg((e as Error).message);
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
  const stage = p.stage ?? job.kind;
  return (
    <section className="job-page">
      <div className="row spread">
        <h1 tabIndex={-1}>{job.kind === 'pipeline' ? 'Processing' : `${job.kind} job`} <StateBadge state={job.state} /></h1>
        <div className="row">
          <a href={`#/projects/${job.project_id}`}>Project</a>
          <span className={`conn conn-${status}`} role="status" aria-live="polite">
            {status === 'open' ? 'live' : status === 'reconnecting' ? 'connection lost: reconnecting…' : status}
          </span>
          {active ? <button className="danger" onClick={() => void cancel()}>Cancel job</button> : null}
        </div>
      </div>
      {cancelMsg ? <p role="status">{cancelMsg}</p> : null}
      <div className="status-line" aria-live="polite">
        <span>Stage: <strong data-testid="stage">{stage}</strong>{live.trainStage && stage === 'train' ? ` (${live.trainStage})` : ''}</span>
        <span>Step: <strong data-testid="step">{live.step}</strong>{live.totalSteps ? ` / ${live.totalSteps}` : ''}</span>
        <span>ETA: <strong>{formatEta(stage === 'train' ? live.eta : p.eta)}</strong></span>
        <span>{p.detail ?? ''}</span>
      </div>
      <Bar fraction={p.fraction ?? 0} label="overall progress" />
      {job.state === 'failed' ? (
        <ErrorBox message={`The job failed${p.stage ? ` during ${p.stage}` : ''}: ${job.error ?? 'no reason given'}`}
                  advice={ADVICE[(p.stage ?? job.kind).split(':')[0]] ?? 'Start the job again from the project page.'} />
      ) : null}
      {job.state === 'cancelled' ? <p className="notice">The job was cancelled. Start it again from the <a href={`#/projects/${job.project_id}/upload`}>upload page</a>.</p> : null}
      {job.state === 'done' ? (
        <div className="notice done" role="status">
          Done. {job.artifacts.asset ? <a className="button primary" href={`#/projects/${job.project_id}/viewer`}>Open the viewer</a> : null}
          {job.artifacts.video ? <> <a className="button" href={job.artifacts.video} download>Download the video (MP4)</a></> : null}
        </div>
      ) : null}
      <ErrorBox message={error} />
      {active || c.ls.length > 0 || frame !== null ? <div className="live">
        <div className="curves">
          <Chart title="Loss" xs={c.ls} ys={c.loss} version={version} color="#f96" />
          <Chart title="PSNR" xs={c.ps} ys={c.psnr} version={version} color="#6cf" unit="dB" />
        </div>
        <PreviewPanel ref={controls} socket={sock} frame={frame} active={active}
                      renderShare={live.renderShare} renderShareTotal={live.renderShareTotal} scene={scene} />
      </div> : null}
      {job.artifacts.capture_report ? <CaptureReport url={job.artifacts.capture_report} pid={job.project_id} scene={scene} /> : null}
    </section>
  );
}
