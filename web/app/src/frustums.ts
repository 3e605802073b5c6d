/** The capture's cameras drawn as frustums over the live preview: each camera's pyramid projected
 *  with the preview's own camera (column-major c2w, OpenGL axes, vertical fov), on a 2D canvas. */

type V3 = [number, number, number];

export interface Frustum {
  c2w: number[];
  fovY: number;
  aspect: number;
  highlight?: boolean;
  heldOut?: boolean;
}

/** Camera-space point (x right, y up, looking along -z) of world point `p` for column-major `c2w`. */
function toCamera(c2w: number[], p: V3): V3 {
  const d: V3 = [p[0] - c2w[12], p[1] - c2w[13], p[2] - c2w[14]];
  return [d[0] * c2w[0] + d[1] * c2w[1] + d[2] * c2w[2], d[0] * c2w[4] + d[1] * c2w[5] + d[2] * c2w[6],
    d[0] * c2w[8] + d[1] * c2w[9] + d[2] * c2w[10]];
}

function fromCamera(c2w: number[], q: V3): V3 {
  return [c2w[12] + q[0] * c2w[0] + q[1] * c2w[4] + q[2] * c2w[8], c2w[13] + q[0] * c2w[1] + q[1] * c2w[5] + q[2] * c2w[9],
    c2w[14] + q[0] * c2w[2] + q[1] * c2w[6] + q[2] * c2w[10]];
}

/** The 5 world points of a frustum (apex, then 4 corners at `depth`). */
export function frustumPoints(f: Frustum, depth: number): V3[] {
  const ty = Math.tan((f.fovY * Math.PI) / 360) * depth;
  const tx = ty * f.aspect;
  return [[0, 0, 0], [-tx, -ty, -depth], [tx, -ty, -depth], [tx, ty, -depth], [-tx, ty, -depth]].map((q) => fromCamera(f.c2w, q as V3));
}

/** Pixel of world point `p` in a `w × h` view from `cam`, or null behind (or at) the camera. */
export function project(cam: { c2w: number[]; fovY: number }, w: number, h: number, p: V3): [number, number] | null {
  const q = toCamera(cam.c2w, p);
  if (q[2] > -1e-3) return null;
  const f = h / 2 / Math.tan((cam.fovY * Math.PI) / 360);
  return [w / 2 + (f * q[0]) / -q[2], h / 2 - (f * q[1]) / -q[2]];
}

/** Draw `frustums` seen from `cam` onto the canvas (cleared first). */
export function drawFrustums(canvas: HTMLCanvasElement, cam: { c2w: number[]; fovY: number }, frustums: Frustum[], depth: number): number {
  const ctx = canvas.getContext('2d');
  if (!ctx) return 0;
  const w = canvas.width;
  const h = canvas.height;
  ctx.clearRect(0, 0, w, h);
  let drawn = 0;
  for (const f of frustums) {
    const px = frustumPoints(f, depth).map((p) => project(cam, w, h, p));
    const edges = [[0, 1], [0, 2], [0, 3], [0, 4], [1, 2], [2, 3], [3, 4], [4, 1]];
    ctx.strokeStyle = f.highlight ? '#ffd34d' : f.heldOut ? '#ff7ad9' : 'rgba(95, 180, 255, 0.9)';
    ctx.lineWidth = f.highlight ? 2 : 1;
    ctx.beginPath();
    let any = false;
    for (const [a, b] of edges) {
      const pa = px[a];
      const pb = px[b];
      if (!pa || !pb) continue;
      ctx.moveTo(pa[0], pa[1]);
      ctx.lineTo(pb[0], pb[1]);
      any = true;
    }
    ctx.stroke();
    if (any) drawn++;
  }
  return drawn;
}
