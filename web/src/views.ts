/**
 * The cameras the photos were taken from (`views.json` beside the asset, docs/viewer.md): the
 * viewer opens at the first training camera, offers every camera in a "views" menu, and keeps its
 * orbit within limits that fit the scene kind. A forward-facing capture seen from outside its
 * cameras' frustums is a cloud of shards, and an object's underside or a room's outside was never
 * photographed, so the orbit stays near where the cameras were.
 *
 * The limits are in OrbitControls' own spherical frame (polar angle from the up axis, azimuth
 * around it, distance to the orbit target), computed from the cameras' positions around the
 * target, with a margin per kind (`MARGINS`).
 */

import * as THREE from 'three';

export const VIEWS_FORMAT = 'heritage-nerf-views';

export interface SceneView {
  name: string;
  label?: string;
  split: 'train' | 'test';
  c2w: number[];
  fovY: number;
  width: number;
  height: number;
}

export interface ViewsJSON {
  format: string;
  version: number;
  kind: string;
  up: [number, number, number];
  target: [number, number, number];
  views: SceneView[];
}

export interface OrbitLimits {
  minPolar: number;
  maxPolar: number;
  minAzimuth: number;
  maxAzimuth: number;
  minDistance: number;
  maxDistance: number;
}

/** Per kind: degrees beyond the cameras' polar / azimuth spread (null: free), and the distance
 *  range as factors of the cameras' nearest / farthest distance to the target. */
export const MARGINS: Record<string, { polar: number; azimuth: number | null; near: number; far: number }> = {
  object: { polar: 35, azimuth: null, near: 0.3, far: 2.5 },
  unbounded: { polar: 25, azimuth: null, near: 0.3, far: 1.3 },
  forward: { polar: 12, azimuth: 15, near: 0.5, far: 1.3 },
  room: { polar: 60, azimuth: null, near: 0.05, far: 1.5 },
};

const isVec = (v: unknown, n: number): boolean => Array.isArray(v) && v.length === n && v.every((x) => Number.isFinite(x));

/** Check a parsed views.json; throws with the reason. Only views with a finite camera are kept. */
export function parseViews(obj: unknown): ViewsJSON {
  const o = obj as Partial<ViewsJSON> | null;
  if (!o || o.format !== VIEWS_FORMAT) throw new Error(`not a ${VIEWS_FORMAT} file`);
  if (o.version !== 1) throw new Error(`views.json version ${String(o.version)}: this viewer reads version 1`);
  if (!Array.isArray(o.views)) throw new Error('views.json has no views list');
  const views = o.views.filter((v) => v && isVec(v.c2w, 16) && Number.isFinite(v.fovY) && v.fovY > 0 && v.fovY < 180);
  return {
    format: VIEWS_FORMAT, version: 1, kind: typeof o.kind === 'string' ? o.kind : 'object',
    up: isVec(o.up, 3) ? (o.up as [number, number, number]) : [0, 0, 1],
    target: isVec(o.target, 3) ? (o.target as [number, number, number]) : [0, 0, 0],
    views: views.map((v) => ({ ...v, split: v.split === 'test' ? 'test' : 'train' })),
  };
}

/** The training views first (the viewer opens at the first), then the held-out ones. */
export function orderedViews(v: ViewsJSON): SceneView[] {
  return [...v.views.filter((x) => x.split === 'train'), ...v.views.filter((x) => x.split !== 'train')];
}

/** Eye position of a view. */
export function viewEye(view: SceneView): THREE.Vector3 {
  return new THREE.Vector3(view.c2w[12], view.c2w[13], view.c2w[14]);
}

/** Where the orbit pivots for a view: the point of its optical axis nearest the scene's target
 *  (so the view is exactly the photo's, and turning it swings around the subject). Rooms pivot a
 *  short way in front of the camera: one looks around from inside. */
export function pivotFor(view: SceneView, views: ViewsJSON): THREE.Vector3 {
  const eye = viewEye(view);
  const fwd = new THREE.Vector3(-view.c2w[8], -view.c2w[9], -view.c2w[10]).normalize();
  const target = new THREE.Vector3(...views.target);
  const along = target.clone().sub(eye).dot(fwd);
  const reach = views.kind === 'room' ? 0.25 * Math.max(eye.distanceTo(target), 1e-3) : Math.max(along, 0.05 * eye.distanceTo(target), 1e-3);
  return eye.addScaledVector(fwd, reach);
}

/** Spherical angles of `eye` around `pivot` in OrbitControls' frame (up mapped to +y). */
export function orbitAngles(eye: THREE.Vector3, pivot: THREE.Vector3, up: THREE.Vector3): { polar: number; azimuth: number; distance: number } {
  const q = new THREE.Quaternion().setFromUnitVectors(up.clone().normalize(), new THREE.Vector3(0, 1, 0));
  const off = eye.clone().sub(pivot).applyQuaternion(q);
  const s = new THREE.Spherical().setFromVector3(off);
  return { polar: s.phi, azimuth: s.theta, distance: s.radius };
}

/** Orbit limits that keep the camera where the photos were taken, for the scene kind. */
export function orbitLimits(views: ViewsJSON, pivot: THREE.Vector3, up: THREE.Vector3): OrbitLimits {
  const m = MARGINS[views.kind] ?? MARGINS.object;
  const deg = Math.PI / 180;
  const train = views.views.filter((v) => v.split === 'train');
  const angles = (train.length ? train : views.views).map((v) => orbitAngles(viewEye(v), pivot, up));
  const polars = angles.map((a) => a.polar);
  const dists = angles.map((a) => a.distance).filter((d) => d > 1e-6);
  const limits: OrbitLimits = {
    minPolar: Math.max(0.02, Math.min(...polars) - m.polar * deg),
    maxPolar: Math.min(Math.PI - 0.02, Math.max(...polars) + m.polar * deg),
    minAzimuth: -Infinity, maxAzimuth: Infinity,
    minDistance: m.near * Math.min(...dists), maxDistance: m.far * Math.max(...dists),
  };
  if (m.azimuth !== null && angles.length) {
    // unwrap around the first camera so a spread across ±180° stays one interval
    const a0 = angles[0].azimuth;
    const rel = angles.map((a) => Math.atan2(Math.sin(a.azimuth - a0), Math.cos(a.azimuth - a0)));
    let lo = a0 + Math.min(...rel) - m.azimuth * deg;
    let hi = a0 + Math.max(...rel) + m.azimuth * deg;
    if (hi - lo < 2 * Math.PI) {
      // OrbitControls wants both ends in [-π, π] (it handles min > max as a wrapped interval)
      const wrap = (x: number) => Math.atan2(Math.sin(x), Math.cos(x));
      lo = wrap(lo);
      hi = wrap(hi);
      limits.minAzimuth = lo;
      limits.maxAzimuth = hi;
    }
  }
  if (!(limits.minDistance > 0)) limits.minDistance = 0;
  if (!(limits.maxDistance > limits.minDistance)) limits.maxDistance = Infinity;
  return limits;
}

/** A view's camera as the viewer takes it: column-major c2w and vertical fov. */
export function viewCamera(view: SceneView): { c2w: number[]; fovY: number } {
  return { c2w: view.c2w, fovY: view.fovY };
}

/** The capture's cameras beside the asset (or at `views=URL`); null when there are none. */
export async function loadViews(url: string): Promise<ViewsJSON | null> {
  let res: Response;
  try {
    res = await fetch(url);
  } catch {
    return null;
  }
  if (res.status === 404) return null;
  if (!res.ok) throw new Error(`${url}: ${res.status} ${res.statusText}`);
  return parseViews(await res.json());
}
