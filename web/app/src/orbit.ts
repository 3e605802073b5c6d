/** An orbit camera for the live preview (z up, as hnerf process captures): azimuth, elevation and
 *  distance around a target, as the column-major camera-to-world (OpenGL axes) the worker takes. */

export interface Orbit {
  azimuth: number; // degrees
  elevation: number; // degrees
  distance: number;
  target: [number, number, number];
  fovY: number;
}

export const DEFAULT_ORBIT: Orbit = { azimuth: -50, elevation: 25, distance: 4, target: [0, 0, 0], fovY: 40 };

type V3 = [number, number, number];
const sub = (a: V3, b: V3): V3 => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const cross = (a: V3, b: V3): V3 => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const norm = (a: V3): V3 => {
  const l = Math.hypot(a[0], a[1], a[2]) || 1;
  return [a[0] / l, a[1] / l, a[2] / l];
};

export function orbitEye(o: Orbit): V3 {
  const az = (o.azimuth * Math.PI) / 180;
  const el = (o.elevation * Math.PI) / 180;
  const t = o.target;
  return [t[0] + o.distance * Math.cos(el) * Math.cos(az), t[1] + o.distance * Math.cos(el) * Math.sin(az),
    t[2] + o.distance * Math.sin(el)];
}

/** 16 numbers, column-major: the camera looks along -z at the target, +y is up-ish. */
export function orbitC2w(o: Orbit): number[] {
  const eye = orbitEye(o);
  const z = norm(sub(eye, o.target));
  const x = norm(cross([0, 0, 1], z));
  const y = cross(z, x);
  return [...x, 0, ...y, 0, ...z, 0, ...eye, 1];
}

/** The orbit after a drag of (dx, dy) CSS pixels (a full width turns it by 360°). */
export function dragOrbit(o: Orbit, dx: number, dy: number, width: number): Orbit {
  const k = 360 / Math.max(width, 1);
  return { ...o, azimuth: o.azimuth - dx * k, elevation: Math.max(-85, Math.min(85, o.elevation + dy * k)) };
}

export function zoomOrbit(o: Orbit, wheel: number): Orbit {
  return { ...o, distance: Math.max(0.2, Math.min(50, o.distance * Math.exp(wheel * 0.001))) };
}

/** A first orbit that looks like the capture: the median camera distance from the origin, the
 *  cameras' mean elevation and the first camera's azimuth. */
export function orbitFromCameras(cams: number[][], base: Orbit = DEFAULT_ORBIT): Orbit {
  const pos = cams.filter((m) => m.length === 16).map((m): V3 => [m[12], m[13], m[14]]);
  if (!pos.length) return base;
  const dist = pos.map((p) => Math.hypot(p[0], p[1], p[2])).sort((a, b) => a - b);
  const d = dist[Math.floor(dist.length / 2)];
  if (!(d > 1e-6)) return base;
  const el = pos.reduce((a, p) => a + Math.asin(Math.max(-1, Math.min(1, p[2] / (Math.hypot(p[0], p[1], p[2]) || 1)))), 0) / pos.length;
  const az = Math.atan2(pos[0][1], pos[0][0]);
  return { ...base, distance: d, elevation: (el * 180) / Math.PI, azimuth: (az * 180) / Math.PI, target: [0, 0, 0] };
}

/** The orbit around `target` whose eye is `eye` (to turn a capture camera into an orbit). */
export function orbitFromEye(eye: V3, target: V3, fovY: number): Orbit {
  const d = sub(eye, target);
  const dist = Math.hypot(d[0], d[1], d[2]) || 1;
  const el = Math.asin(Math.max(-1, Math.min(1, d[2] / dist)));
  return { azimuth: (Math.atan2(d[1], d[0]) * 180) / Math.PI, elevation: Math.max(-85, Math.min(85, (el * 180) / Math.PI)),
    distance: dist, target: [target[0], target[1], target[2]], fovY };
}
