/**
 * Camera-path playback in the viewer's render loop, and recording of the playing canvas to a
 * video file with MediaRecorder.
 */

import { CameraPath, CameraPathError } from './camera-path';
import type { Viewer } from './viewer';

export class PathPlayer {
  path = new CameraPath();
  time = 0;
  playing = false;
  loop = true;
  /** Called when the time or the playing state changes (for the UI). */
  onChange: () => void = () => {};
  private readonly viewer: Viewer;
  private finished: Array<() => void> = [];

  constructor(viewer: Viewer) {
    this.viewer = viewer;
    viewer.beforeFrame.push((dt) => this.tick(dt));
  }

  setPath(path: CameraPath): void {
    this.pause();
    this.path = path;
    this.time = 0;
    this.onChange();
  }

  play(opts: { loop?: boolean } = {}): void {
    if (!this.path.playable) throw new CameraPathError('the camera path has no keyframes');
    if (opts.loop !== undefined) this.loop = opts.loop;
    if (this.time >= this.path.duration) this.time = 0;
    this.playing = true;
    this.viewer.setPose(this.path.sample(this.time));
    this.onChange();
  }

  pause(): void {
    this.playing = false;
    this.onChange();
  }

  /** Jump to time t (seconds) and show that pose. */
  seek(t: number): void {
    if (!this.path.playable) return;
    this.time = Math.min(Math.max(t, 0), this.path.duration);
    this.viewer.setPose(this.path.sample(this.time));
    this.onChange();
  }

  /** Resolves when a playback without looping reaches the end. */
  whenFinished(): Promise<void> {
    return new Promise((resolve) => this.finished.push(resolve));
  }

  private tick(dt: number): void {
    if (!this.playing) return;
    let t = this.time + Math.min(dt, 0.25);
    if (t >= this.path.duration) {
      if (this.loop) {
        t %= this.path.duration;
      } else {
        t = this.path.duration;
        this.playing = false;
        const done = this.finished;
        this.finished = [];
        queueMicrotask(() => done.forEach((f) => f()));
      }
    }
    this.time = t;
    this.viewer.setPose(this.path.sample(t));
    this.onChange();
  }
}

const MIME_TYPES = ['video/mp4;codecs=avc1', 'video/webm;codecs=vp9', 'video/webm;codecs=vp8', 'video/webm'];

export interface Recording {
  blob: Blob;
  mimeType: string;
  seconds: number;
}

/** Play the path once from the start while MediaRecorder captures the canvas. */
export async function recordPath(viewer: Viewer, player: PathPlayer): Promise<Recording> {
  if (typeof MediaRecorder === 'undefined' || !viewer.canvas.captureStream) {
    throw new Error('this browser cannot record a canvas (no MediaRecorder)');
  }
  if (!player.path.playable) throw new CameraPathError('add keyframes before recording');
  const mimeType = MIME_TYPES.find((m) => MediaRecorder.isTypeSupported(m)) ?? '';
  const stream = viewer.canvas.captureStream(player.path.fps);
  const rec = new MediaRecorder(stream, mimeType ? { mimeType, videoBitsPerSecond: 8e6 } : {});
  const chunks: Blob[] = [];
  rec.ondataavailable = (e) => { if (e.data.size) chunks.push(e.data); };
  const stopped = new Promise<void>((resolve) => { rec.onstop = () => resolve(); });
  const t0 = performance.now();
  player.pause();
  player.seek(0);
  rec.start(250);
  const done = player.whenFinished();
  player.play({ loop: false });
  await done;
  // let the last frame reach the stream
  await new Promise((r) => setTimeout(r, 2 * (1000 / player.path.fps)));
  rec.stop();
  await stopped;
  stream.getTracks().forEach((t) => t.stop());
  player.loop = true;
  return { blob: new Blob(chunks, { type: rec.mimeType || mimeType || 'video/webm' }), mimeType: rec.mimeType, seconds: (performance.now() - t0) / 1000 };
}

export function download(blob: Blob, name: string): void {
  const url = URL.createObjectURL(blob);
  const a = document.createElement('a');
  a.href = url;
  a.download = name;
  document.body.appendChild(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10_000);
}
