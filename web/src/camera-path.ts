/**
 * Camera paths: the one JSON format of docs/camera-path.md, its validation, and its
 * interpolation (the same maths as heritage_nerf.render.camera_path, checked by the browser test).
 *
 * - Positions: a cubic Hermite spline in time whose tangents are Catmull-Rom finite differences,
 *   m_k = (p_{k+1} - p_{k-1}) / (t_{k+1} - t_{k-1}), one-sided at the two ends
 *   (m_0 = (p_1 - p_0) / (t_1 - t_0)). With evenly spaced keyframes this is the uniform
 *   Catmull-Rom spline with reflected end points.
 * - Orientation: slerp (shortest arc) between the two keyframes around t; fovY: linear.
 * - Frame i of N = max(1, round(duration * fps)) is at t_i = duration * i / (N - 1) (t_0 = 0).
 *
 * Nothing here depends on three.js, so it can be evaluated on its own.
 */

export const PATH_FORMAT = 'heritage-nerf-camera-path';
export const PATH_VERSION = 1;

export type Vec3 = [number, number, number];
export type Quat = [number, number, number, number];

/** One keyframe: camera centre, camera-to-world rotation (x, y, z, w; OpenGL axes), vertical fov. */
export interface Keyframe {
  time: number;
  position: Vec3;
  quaternion: Quat;
  fovY: number;
}

export interface CameraPathJSON {
  format: typeof PATH_FORMAT;
  version: number;
  fps: number;
  duration: number;
  width?: number;
  height?: number;
  interpolation: 'catmull-rom';
  keyframes: Keyframe[];
}

export interface Pose {
  position: Vec3;
  quaternion: Quat;
  fovY: number;
}

export class CameraPathError extends Error {}

function finite(x: unknown): x is number {
  return typeof x === 'number' && Number.isFinite(x);
}

function vector(x: unknown, n: number, where: string): number[] {
  if (!Array.isArray(x) || x.length !== n || !x.every(finite)) {
    throw new CameraPathError(`${where} must be a list of ${n} numbers`);
  }
  return x.slice();
}

/** Validate a parsed camera-path JSON object; returns a normalised copy (unit quaternions). */
export function parseCameraPath(obj: unknown): CameraPathJSON {
  if (typeof obj !== 'object' || obj === null || Array.isArray(obj)) {
    throw new CameraPathError('a camera path is a JSON object');
  }
  const d = obj as Record<string, unknown>;
  if (d.format !== PATH_FORMAT) throw new CameraPathError(`format must be "${PATH_FORMAT}"`);
  if (d.version !== PATH_VERSION) {
    throw new CameraPathError(`version ${String(d.version)} is not supported (this viewer reads ${PATH_VERSION})`);
  }
  if (!finite(d.fps) || d.fps <= 0) throw new CameraPathError('fps must be a positive number');
  if (!finite(d.duration) || d.duration <= 0) throw new CameraPathError('duration must be a positive number (seconds)');
  const interp = d.interpolation ?? 'catmull-rom';
  if (interp !== 'catmull-rom') throw new CameraPathError(`interpolation "${String(interp)}" is not supported (catmull-rom)`);
  for (const k of ['width', 'height'] as const) {
    const v = d[k];
    if (v !== undefined && v !== null && !(Number.isInteger(v) && (v as number) > 0)) {
      throw new CameraPathError(`${k} must be a positive integer`);
    }
  }
  if (!Array.isArray(d.keyframes) || d.keyframes.length === 0) throw new CameraPathError('keyframes must be a non-empty list');
  const keyframes: Keyframe[] = d.keyframes.map((k: unknown, i: number) => {
    const where = `keyframes[${i}]`;
    if (typeof k !== 'object' || k === null) throw new CameraPathError(`${where} must be an object`);
    const kf = k as Record<string, unknown>;
    if (!finite(kf.time) || kf.time < 0 || kf.time > (d.duration as number) + 1e-9) {
      throw new CameraPathError(`${where}.time must be a number of seconds in [0, duration]`);
    }
    const q = vector(kf.quaternion, 4, `${where}.quaternion`);
    const n = Math.hypot(q[0], q[1], q[2], q[3]);
    if (n < 1e-8) throw new CameraPathError(`${where}.quaternion must not be zero`);
    if (!finite(kf.fovY) || kf.fovY <= 0 || kf.fovY >= 180) throw new CameraPathError(`${where}.fovY must be in (0, 180) degrees`);
    return {
      time: kf.time,
      position: vector(kf.position, 3, `${where}.position`) as Vec3,
      quaternion: q.map((x) => x / n) as Quat,
      fovY: kf.fovY,
    };
  });
  for (let i = 1; i < keyframes.length; i++) {
    if (!(keyframes[i].time > keyframes[i - 1].time)) throw new CameraPathError(`keyframe times must increase (keyframes[${i}])`);
  }
  const out: CameraPathJSON = {
    format: PATH_FORMAT, version: PATH_VERSION, fps: d.fps, duration: d.duration,
    interpolation: 'catmull-rom', keyframes,
  };
  if (d.width) out.width = d.width as number;
  if (d.height) out.height = d.height as number;
  return out;
}

export function frameCount(path: CameraPathJSON): number {
  return Math.max(1, Math.round(path.duration * path.fps));
}

export function frameTimes(path: CameraPathJSON): number[] {
  const n = frameCount(path);
  return Array.from({ length: n }, (_, i) => (n === 1 ? 0 : (path.duration * i) / (n - 1)));
}

/** Shortest-arc spherical interpolation of unit quaternions (x, y, z, w). */
export function slerp(a: Quat, b: Quat, u: number): Quat {
  let dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
  let bb = b;
  if (dot < 0) {
    bb = [-b[0], -b[1], -b[2], -b[3]];
    dot = -dot;
  }
  let wa: number;
  let wb: number;
  if (dot > 0.9995) {
    wa = 1 - u;
    wb = u;
  } else {
    const theta = Math.acos(Math.min(1, dot));
    const s = Math.sin(theta);
    wa = Math.sin((1 - u) * theta) / s;
    wb = Math.sin(u * theta) / s;
  }
  const q = [0, 1, 2, 3].map((i) => wa * a[i] + wb * bb[i]);
  const n = Math.hypot(q[0], q[1], q[2], q[3]);
  return q.map((x) => x / n) as Quat;
}

function tangent(kf: Keyframe[], k: number): Vec3 {
  const n = kf.length;
  const lo = Math.max(0, k - 1);
  const hi = Math.min(n - 1, k + 1);
  const dt = kf[hi].time - kf[lo].time;
  return [0, 1, 2].map((i) => (kf[hi].position[i] - kf[lo].position[i]) / dt) as Vec3;
}

/** The camera pose at time t (seconds; clamped to the first and last keyframes). */
export function samplePath(path: CameraPathJSON, t: number): Pose {
  const kf = path.keyframes;
  const last = kf.length - 1;
  if (kf.length === 1 || t <= kf[0].time) return copyPose(kf[0]);
  if (t >= kf[last].time) return copyPose(kf[last]);
  let k = 0;
  while (k < last - 1 && t >= kf[k + 1].time) k++;
  const a = kf[k];
  const b = kf[k + 1];
  const h = b.time - a.time;
  const u = (t - a.time) / h;
  const u2 = u * u;
  const u3 = u2 * u;
  const h00 = 2 * u3 - 3 * u2 + 1;
  const h10 = u3 - 2 * u2 + u;
  const h01 = -2 * u3 + 3 * u2;
  const h11 = u3 - u2;
  const ma = tangent(kf, k);
  const mb = tangent(kf, k + 1);
  const position = [0, 1, 2].map(
    (i) => h00 * a.position[i] + h10 * h * ma[i] + h01 * b.position[i] + h11 * h * mb[i],
  ) as Vec3;
  return { position, quaternion: slerp(a.quaternion, b.quaternion, u), fovY: a.fovY + u * (b.fovY - a.fovY) };
}

function copyPose(k: Keyframe): Pose {
  return { position: [...k.position], quaternion: [...k.quaternion], fovY: k.fovY };
}

/** Poses of every frame of the path (see frameTimes). */
export function sampleFrames(path: CameraPathJSON): Pose[] {
  return frameTimes(path).map((t) => samplePath(path, t));
}

/**
 * The editable path of the viewer: an ordered list of keyframes. Editing (add, delete, move,
 * a new duration) spaces the keyframes evenly over the duration; a loaded path keeps its times
 * until it is edited.
 */
export class CameraPath {
  keyframes: Keyframe[] = [];
  fps = 30;
  duration = 5;
  width?: number;
  height?: number;

  add(pose: Pose, index = this.keyframes.length): number {
    this.keyframes.splice(index, 0, { time: 0, ...copyPose({ time: 0, ...pose }) });
    this.respace();
    return index;
  }

  remove(index: number): void {
    this.keyframes.splice(index, 1);
    this.respace();
  }

  /** Move keyframe `index` by `delta` places; returns its new index. */
  move(index: number, delta: number): number {
    const to = Math.min(this.keyframes.length - 1, Math.max(0, index + delta));
    const [k] = this.keyframes.splice(index, 1);
    this.keyframes.splice(to, 0, k);
    this.respace();
    return to;
  }

  setDuration(seconds: number): void {
    if (!(seconds > 0)) throw new CameraPathError('duration must be positive');
    this.duration = seconds;
    this.respace();
  }

  setFps(fps: number): void {
    if (!(fps > 0)) throw new CameraPathError('fps must be positive');
    this.fps = fps;
  }

  /** Spread the keyframes evenly over [0, duration]. */
  respace(): void {
    const n = this.keyframes.length;
    this.keyframes.forEach((k, i) => { k.time = n === 1 ? 0 : (this.duration * i) / (n - 1); });
  }

  get playable(): boolean {
    return this.keyframes.length > 0;
  }

  toJSON(): CameraPathJSON {
    const out: CameraPathJSON = {
      format: PATH_FORMAT, version: PATH_VERSION, fps: this.fps, duration: this.duration,
      interpolation: 'catmull-rom', keyframes: this.keyframes.map((k) => ({ ...copyPose(k), time: k.time })),
    };
    if (this.width) out.width = this.width;
    if (this.height) out.height = this.height;
    return out;
  }

  static fromJSON(obj: unknown): CameraPath {
    const d = parseCameraPath(obj);
    const p = new CameraPath();
    p.fps = d.fps;
    p.duration = d.duration;
    p.width = d.width;
    p.height = d.height;
    p.keyframes = d.keyframes;
    return p;
  }

  sample(t: number): Pose {
    return samplePath(this.toJSON(), t);
  }
}
