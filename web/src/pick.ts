/**
 * Picking a point on the model: the one function the annotations, the measuring tool and the
 * scale tool all use (docs/viewer.md, "Picking", has the maths for a Python replica).
 *
 * The G-buffer's texture 2 holds, per sub-sample, the unit direction from the eye to the surface
 * fragment and its distance, so the picked point is that fragment's world position itself:
 * P = eye + dir * dist. No depth-buffer unprojection, so no near/far precision enters. Whatever
 * the section plane cuts away was discarded in the G-buffer pass, so it is never picked.
 */

import type { Viewer } from './viewer';

export type Vec3 = [number, number, number];

export interface Picked {
  /** The world point (scene units). */
  point: Vec3;
  /** Its distance from the eye. */
  distance: number;
  /** The G-buffer texel read (row 0 at the bottom, as WebGL counts). */
  texel: [number, number];
}

/**
 * The surface point under CSS pixel (x, y) of the viewer's canvas (from its top-left corner), or
 * null where no surface is (empty sky, or cut away by the section plane). Draws a frame first so
 * that the G-buffer matches the current camera.
 */
export function pickSurface(viewer: Viewer, x: number, y: number): Picked | null {
  const gb = viewer.gbufferTarget();
  if (!gb || !viewer.asset) return null;
  viewer.renderFrame(false); // without the sky: a click on it finds no surface
  const rect = viewer.canvas.getBoundingClientRect();
  if (!(x >= 0 && y >= 0 && x < rect.width && y < rect.height)) return null;
  // CSS pixel -> G-buffer sub-sample: the G-buffer spans the canvas, W*s x H*s texels
  const gx = Math.min(gb.width - 1, Math.floor((x / rect.width) * gb.width));
  const gy = Math.min(gb.height - 1, Math.floor((1 - y / rect.height) * gb.height));
  const px = new Float32Array(4);
  viewer.renderer.readRenderTargetPixels(gb, gx, gy, 1, 1, px, undefined, 2);
  const dist = px[3];
  if (!(dist > 0) || !Number.isFinite(dist)) return null; // cleared texel: nothing was drawn there
  const eye = viewer.viewCamera.position; // the G-buffer's eye (the orthographic one far behind, in that mode)
  return { point: [eye.x + px[0] * dist, eye.y + px[1] * dist, eye.z + px[2] * dist], distance: dist, texel: [gx, gy] };
}
