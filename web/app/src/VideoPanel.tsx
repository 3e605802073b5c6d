/**
 * "Render video": a render job on the server along the camera path of the editor (two keyframes
 * or more; otherwise an orbit around the object), with a progress bar, then the MP4 as a download.
 */

import { useEffect, useState } from 'react';

import type { PathPlayer } from '../../src/player';
import { api, type Job } from './api';
import { Bar, ErrorBox, StateBadge } from './components';

export function VideoPanel({ pid, player }: { pid: string; player: PathPlayer }) {
  const [size, setSize] = useState(256);
  const [seconds, setSeconds] = useState(2);
  const [fps, setFps] = useState(12);
  const [job, setJob] = useState<Job | null>(null);
  const [error, setError] = useState<string | null>(null);

  useEffect(() => {
    if (!job || !(job.state === 'queued' || job.state === 'running')) return;
    const t = window.setTimeout(() => {
      api<Job>(`/api/jobs/${job.id}`).then(setJob).catch((e) => setError(e.message));
    }, 1000);
    return () => window.clearTimeout(t);
  }, [job]);

  const start = async () => {
    setError(null);
    const path = player.path;
    const body: Record<string, unknown> = { kind: 'render', video_size: size, video_fps: fps, video_seconds: seconds };
    if (path.keyframes.length >= 2) {
      const json = path.toJSON();
      body.camera_path = { ...json, fps, width: size, height: size };
    }
    try {
      setJob(await api<Job>(`/api/projects/${pid}/jobs`, { method: 'POST', json: body }));
    } catch (e) {
      setError((e as Error).message);
    }
  };

  // the editor (web/src/ui.ts) changes the path in place: look at its keyframes twice a second
  const [n, setN] = useState(player.path.keyframes.length);
  useEffect(() => {
    const t = window.setInterval(() => setN(player.path.keyframes.length), 500);
    return () => window.clearInterval(t);
  }, [player]);
  const busy = job !== null && (job.state === 'queued' || job.state === 'running');
  return (
    <section className="video" aria-labelledby="video-title">
      <h2 id="video-title">Render video</h2>
      <p className="muted small">Along the camera path (two keyframes or more, "+ Keyframe"; its duration is the
        path's, the size and fps are these), or else an orbit of the length below.</p>
      <div className="row">
        <label className="inline"><span>Size</span>
          <select name="video-size" value={size} onChange={(e) => setSize(Number(e.target.value))}>
            {[128, 256, 512, 720, 1080].map((s) => <option key={s} value={s}>{s} px</option>)}
          </select></label>
        <label className="inline"><span>fps</span>
          <input name="video-fps" type="number" min={1} max={60} value={fps} onChange={(e) => setFps(Number(e.target.value))} /></label>
        <label className="inline"><span>Orbit seconds</span>
          <input name="video-seconds" type="number" min={0.5} max={600} step={0.5} value={seconds}
                 onChange={(e) => setSeconds(Number(e.target.value))} /></label>
      </div>
      <button onClick={() => void start()} disabled={busy}>Render video</button>
      <span className="muted small" role="status" data-keyframes={n}>{n >= 2 ? ` along the path (${n} keyframes)` : ' as an orbit'}</span>
      <ErrorBox message={error} />
      {job ? (
        <div className="video-job" data-state={job.state}>
          <p>Video job <StateBadge state={job.state} /> <a href={`#/jobs/${job.id}`}>details</a></p>
          <Bar fraction={job.progress.fraction ?? 0} label="video rendering progress" />
          {job.state === 'failed' ? <ErrorBox message={job.error ?? 'the render failed'} advice="Check the camera path and try again." /> : null}
          {job.state === 'done' && job.artifacts.video ? (
            <p><a className="button primary" href={job.artifacts.video} download="video.mp4">Download the MP4</a></p>
          ) : null}
        </div>
      ) : null}
    </section>
  );
}
