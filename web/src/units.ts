/**
 * Lengths for readouts: the asset manifest's `scale` (docs/asset-format.md, "scale") turns scene
 * units into mm / cm / m with the uncertainty; without a scale every readout says "units (unscaled)".
 * The measurement maths (distance, polyline, height above a plane, angle) is here too, plain
 * functions the server repeats in Python (server/routes_measure.py).
 */

import type { Vec3 } from './pick';

export interface ScaleInfo {
  metres_per_unit: number | null;
  method: 'sensor' | 'length' | 'exif' | 'none' | string;
  /** Relative standard uncertainty of metres_per_unit (0.01 = 1 %), or null when unknown. */
  residual: number | null;
  note?: string;
}

export const UNSCALED: ScaleInfo = { metres_per_unit: null, method: 'none', residual: null, note: 'no scale set' };

/** The manifest's scale object, checked (anything malformed reads as unscaled). */
export function scaleOf(manifest: Record<string, unknown>): ScaleInfo {
  const s = manifest.scale as Partial<ScaleInfo> | undefined;
  if (!s || typeof s !== 'object') return UNSCALED;
  const m = s.metres_per_unit;
  if (typeof m !== 'number' || !(m > 0) || !Number.isFinite(m)) return { ...UNSCALED, method: 'none', note: s.note };
  const r = typeof s.residual === 'number' && Number.isFinite(s.residual) && s.residual >= 0 ? s.residual : null;
  return { metres_per_unit: m, method: String(s.method ?? 'length'), residual: r, note: s.note };
}

/** A metric length in the unit its size suits: [value in that unit, unit, decimals]. */
function metricUnit(m: number): [number, string, number] {
  const a = Math.abs(m);
  if (a < 0.01) return [m * 1000, 'mm', 1];
  if (a < 1) return [m * 100, 'cm', 2];
  return [m, 'm', 3];
}

/**
 * A length in scene units as a readout: "12.34 cm ± 0.12 cm" (the ± is value * residual, the
 * scale's standard uncertainty), "12.34 cm" with no residual, "0.1234 units (unscaled)" without a scale.
 */
export function formatLength(units: number, scale: ScaleInfo): string {
  if (scale.metres_per_unit === null) return `${units.toPrecision(4)} units (unscaled)`;
  const m = units * scale.metres_per_unit;
  const [v, unit, dec] = metricUnit(m);
  let text = `${v.toFixed(dec)} ${unit}`;
  if (scale.residual) text += ` ± ${Math.abs(v * scale.residual).toFixed(dec)} ${unit}`;
  return text;
}

/** A length in scene units for a scale bar label: "5 cm", "0.2 units". */
export function formatBar(units: number, scale: ScaleInfo): string {
  if (scale.metres_per_unit === null) return `${Number(units.toPrecision(3))} units`;
  const [v, unit] = metricUnit(units * scale.metres_per_unit);
  return `${Number(v.toPrecision(3))} ${unit}`;
}

export function sub(a: Vec3, b: Vec3): Vec3 {
  return [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
}

export function dot(a: Vec3, b: Vec3): number {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

export function cross(a: Vec3, b: Vec3): Vec3 {
  return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
}

export function norm(a: Vec3): number {
  return Math.sqrt(dot(a, a));
}

/** Euclidean distance, scene units. */
export function distance(a: Vec3, b: Vec3): number {
  return norm(sub(b, a));
}

/** Total length of a polyline, scene units. */
export function polylineLength(pts: Vec3[]): number {
  let s = 0;
  for (let i = 1; i < pts.length; i++) s += distance(pts[i - 1], pts[i]);
  return s;
}

export interface Plane {
  point: Vec3;
  /** Unit normal. */
  normal: Vec3;
}

/** The plane through three points, its normal turned to +z's side; null when they are on a line. */
export function planeFrom3(a: Vec3, b: Vec3, c: Vec3): Plane | null {
  const n = cross(sub(b, a), sub(c, a));
  const l = norm(n);
  if (l < 1e-12) return null;
  const s = n[2] < 0 ? -1 / l : 1 / l;
  return { point: a, normal: [n[0] * s, n[1] * s, n[2] * s] };
}

/** Signed height of p above the plane (positive on the side the normal points to), scene units. */
export function heightAbove(plane: Plane, p: Vec3): number {
  return dot(sub(p, plane.point), plane.normal);
}

/** The angle at vertex v between a and b, degrees; NaN when a or b is v. */
export function angleAt(a: Vec3, v: Vec3, b: Vec3): number {
  const x = sub(a, v);
  const y = sub(b, v);
  const l = norm(x) * norm(y);
  if (l < 1e-24) return NaN;
  return (Math.acos(Math.max(-1, Math.min(1, dot(x, y) / l))) * 180) / Math.PI;
}
