/**
 * The platform's HTTP API (docs/server.md) as typed helpers: JSON requests whose errors carry the
 * server's `detail` message, one-file uploads through XMLHttpRequest (for upload progress), and
 * the job's live WebSocket with reconnects.
 */

export const META_FIELDS = [
  ['title', 'Title'],
  ['object', 'Object or practice'],
  ['place', 'Place'],
  ['community', 'Community / bearers'],
  ['date', 'Date'],
  ['creator', 'Creator'],
  ['licence', 'Licence / rights'],
  ['description', 'Description'],
] as const;

export type MetaKey = (typeof META_FIELDS)[number][0];
export type Meta = Record<MetaKey, string>;

export interface Project extends Meta {
  id: string;
  created: number;
  updated: number;
  uploads?: number;
  jobs?: string[];
  asset?: boolean;
  /** photos uploaded since the last capture (null: no capture yet) */
  new_photos?: number | null;
  /** the caller's role on the project (roles.ts: what the app shows) */
  you?: 'owner' | 'editor' | 'viewer' | null;
}

/** One stage of a job as its progress lists it: done (seconds), running (seconds so far, ETA) or
 *  pending (the plan's estimate). */
export interface StageRow {
  name: string;
  state: 'done' | 'running' | 'pending';
  seconds?: number;
  eta?: number | null;
  estimate?: number | null;
}

export interface JobProgress {
  fraction?: number;
  eta?: number | null;
  stage?: string;
  stage_name?: string;
  stage_fraction?: number;
  stage_eta?: number | null;
  detail?: string | null;
  step?: number;
  stages?: StageRow[];
}

/** A setting of the job's plan, with the reason it was chosen (or "as given"). */
export interface Choice {
  name: string;
  value: unknown;
  why: string;
  given: boolean;
}

export interface Plan {
  budget_minutes?: number;
  choices?: Choice[];
  estimates?: Record<string, number | null>;
  training?: { preset: string; downscale: number; minutes: number; width: number; height: number };
  views?: { train: number; held_out: number };
  device?: string;
  cpus?: number;
}

export interface Evaluation {
  views: number;
  metrics: { psnr: number; ssim: number; lpips: number } | null;
  held_out: boolean;
  pairs: Array<{ name: string; file: string; psnr: number; ssim: number; lpips: number }>;
  verdict: { label: string; text: string; advice: string[] };
  width?: number;
  height?: number;
}

export type JobState = 'queued' | 'running' | 'paused' | 'done' | 'failed' | 'cancelled';

export interface Job {
  id: string;
  project_id: string;
  kind: string;
  state: JobState;
  progress: JobProgress;
  error: string | null;
  artifacts: Record<string, string>;
  params: Record<string, unknown>;
  result?: { plan?: Plan; stages?: Record<string, Record<string, unknown>>; seconds?: Record<string, number>;
    /** A pipeline's video, rendered afterwards as a job of its own. */
    video_job?: string };
  created: number;
  started: number | null;
  finished: number | null;
}

/** The job's plan and evaluation, from its result. */
export function planOf(job: Job | null): Plan | null {
  return (job?.result?.plan as Plan | undefined) ?? null;
}

export function evaluationOf(job: Job | null): Evaluation | null {
  return (job?.result?.stages?.evaluate as unknown as Evaluation | undefined) ?? null;
}

/** GET /api/projects/{id}/views: the capture's cameras (training first, then held out). */
export interface SceneViews {
  kind: string;
  target: [number, number, number];
  up: [number, number, number];
  views: Array<{ name: string; label: string; split: 'train' | 'test'; c2w: number[]; fovY: number; width: number; height: number }>;
}

export interface Annotation {
  id: string;
  title: string;
  text: string;
  anchor: [number, number, number];
  camera?: { c2w: number[]; fovY: number } | null;
}

export interface UploadRow {
  id: string;
  kind: string;
  name: string;
  bytes: number;
}

/** GET /api/projects/{id}/scene: sparse points [x, y, z, r, g, b] and cameras (column-major c2w). */
export interface SceneSummary {
  points: number[][];
  cameras: number[][];
}

export class ApiError extends Error {
  constructor(readonly status: number, message: string) {
    super(message);
  }
}

export function emptyMeta(): Meta {
  return Object.fromEntries(META_FIELDS.map(([k]) => [k, ''])) as Meta;
}

/** The `detail` of a FastAPI error body (a string, or pydantic's list of problems). */
export function detailOf(body: unknown, fallback: string): string {
  const d = (body as { detail?: unknown } | null)?.detail;
  if (typeof d === 'string') return d;
  if (Array.isArray(d)) {
    return d.map((x) => `${(x.loc ?? []).slice(1).join('.')}: ${x.msg}`).join('; ');
  }
  return fallback;
}

export async function api<T>(path: string, init: RequestInit & { json?: unknown } = {}): Promise<T> {
  const { json, ...rest } = init;
  const opts: RequestInit = { ...rest, headers: { ...(rest.headers ?? {}) } };
  if (json !== undefined) {
    opts.body = JSON.stringify(json);
    (opts.headers as Record<string, string>)['Content-Type'] = 'application/json';
  }
  let res: Response;
  try {
    res = await fetch(path, opts);
  } catch (e) {
    throw new ApiError(0, `the server does not answer (${(e as Error).message}): is hnerf serve running?`);
  }
  const text = await res.text();
  let body: unknown = null;
  try {
    body = text ? JSON.parse(text) : null;
  } catch {
    body = null;
  }
  if (!res.ok) throw new ApiError(res.status, detailOf(body, `${res.status} ${res.statusText}`));
  return body as T;
}

/** One file to the project's uploads with progress; resolves to the stored rows or rejects
 *  with the server's message for that file. */
export function uploadFile(pid: string, file: File, onProgress: (fraction: number) => void): {
  done: Promise<UploadRow[]>; abort: () => void;
} {
  const xhr = new XMLHttpRequest();
  const done = new Promise<UploadRow[]>((resolve, reject) => {
    xhr.open('POST', `/api/projects/${pid}/uploads`);
    xhr.upload.onprogress = (e) => { if (e.lengthComputable) onProgress(e.loaded / e.total); };
    xhr.onload = () => {
      let body: unknown = null;
      try {
        body = JSON.parse(xhr.responseText);
      } catch {
        body = null;
      }
      if (xhr.status >= 200 && xhr.status < 300) {
        onProgress(1);
        resolve((body as { files: UploadRow[] }).files);
      } else {
        reject(new ApiError(xhr.status, detailOf(body, `${xhr.status} ${xhr.statusText}`)));
      }
    };
    xhr.onerror = () => reject(new ApiError(0, 'the upload was cut off: check the connection and retry'));
    xhr.onabort = () => reject(new ApiError(0, 'cancelled'));
    const form = new FormData();
    form.append('files', file, file.name);
    xhr.send(form);
  });
  return { done, abort: () => xhr.abort() };
}

/** An event's JSON; Python writes NaN (a loss before the first step, say) where JSON has null. */
function parseEvent(text: string): Record<string, unknown> | null {
  try {
    return JSON.parse(text) as Record<string, unknown>;
  } catch {
    try {
      return JSON.parse(text.replace(/\bNaN\b|-?\bInfinity\b/g, 'null')) as Record<string, unknown>;
    } catch {
      return null;
    }
  }
}

export type SocketStatus = 'connecting' | 'open' | 'reconnecting' | 'closed';

/**
 * `WS /api/jobs/{id}/events` that reconnects after a lost connection (1, 2, 4 … 10 s). Events
 * replayed by the server's history after a reconnect are dropped by their `seq`; a binary frame
 * is handed over with the `preview` event it follows.
 */
export class JobSocket {
  onEvent: (ev: Record<string, unknown>) => void = () => {};
  onFrame: (png: Blob, ev: Record<string, unknown> | null) => void = () => {};
  onStatus: (s: SocketStatus) => void = () => {};
  onOpen: () => void = () => {};
  private ws: WebSocket | null = null;
  private lastSeq = 0;
  private lastPreview: Record<string, unknown> | null = null;
  private retry = 0;
  private timer: number | undefined;
  private closed = false;

  constructor(private readonly jobId: string) {}

  connect(): void {
    const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
    const ws = new WebSocket(`${proto}//${location.host}/api/jobs/${this.jobId}/events`);
    ws.binaryType = 'blob';
    this.ws = ws;
    this.onStatus(this.retry ? 'reconnecting' : 'connecting');
    ws.onopen = () => {
      this.retry = 0;
      this.onStatus('open');
      this.onOpen();
    };
    ws.onmessage = (m) => {
      if (typeof m.data !== 'string') {
        this.onFrame(m.data as Blob, this.lastPreview);
        return;
      }
      const ev = parseEvent(m.data);
      if (!ev) return;
      const seq = typeof ev.seq === 'number' ? ev.seq : null;
      if (seq !== null) {
        if (seq <= this.lastSeq) return;
        this.lastSeq = seq;
      }
      if (ev.type === 'preview') this.lastPreview = ev;
      this.onEvent(ev);
    };
    ws.onclose = () => {
      this.ws = null;
      if (this.closed) return;
      this.onStatus('reconnecting');
      const wait = Math.min(10_000, 1000 * 2 ** this.retry++);
      this.timer = window.setTimeout(() => this.connect(), wait);
    };
  }

  send(msg: unknown): boolean {
    if (!this.ws || this.ws.readyState !== WebSocket.OPEN) return false;
    this.ws.send(JSON.stringify(msg));
    return true;
  }

  /** Drop the connection as a network failure would (tests, and the "reconnect" button). */
  drop(): void {
    this.ws?.close();
  }

  close(): void {
    this.closed = true;
    window.clearTimeout(this.timer);
    this.ws?.close();
    this.onStatus('closed');
  }
}

export function thumbnailUrl(pid: string, uid: string, size = 160): string {
  return `/api/projects/${pid}/uploads/${uid}/thumbnail?size=${size}`;
}

export function formatEta(s: number | null | undefined): string {
  if (s == null || !Number.isFinite(s)) return '–';
  if (s < 60) return `${Math.round(s)} s`;
  const m = Math.floor(s / 60);
  const r = Math.round(s % 60);
  return r === 60 ? `${m + 1} min 0 s` : `${m} min ${r} s`;
}

export const STAGE_LABELS: Record<string, string> = {
  process: 'capture', train: 'training', bake: 'bake', evaluate: 'evaluation', render: 'video',
};
