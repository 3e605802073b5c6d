"""Nearest accepted triangle hit of each ray of a pinhole camera, by screen-space binning.

What a rasteriser with a depth test and ``discard`` computes, done as exact ray casting:

1. every ray ``r`` (all from the camera centre) gets image-plane coordinates
   ``(x, y) = (d_c.x, d_c.y) / -d_c.z`` (``d_c`` its direction in camera axes, OpenGL: looking
   along -z) and falls into one bin of a ``gw x gh`` grid spanning the rays' coordinates;
2. every triangle in front of the camera is projected the same way; the bins its bounding box
   overlaps are the only ones whose rays can hit it (a triangle crossing the near plane gets
   every bin, one entirely behind gets none);
3. each (triangle, ray in a listed bin) pair is tested exactly (Möller–Trumbore); a hit is a
   candidate when ``accept(tri, b1, b2)`` says so (the viewer's discard of empty texels), and each
   ray keeps its nearest candidate (ties: the lowest triangle index).

Pairs are processed in chunks of whole triangles, at most ``max_pairs`` tests at a time.
"""

from __future__ import annotations

import torch

from heritage_nerf.functional.quads import ray_triangle


def _bins_of(x, lo, step, n):
    return ((x - lo) / step).floor().clamp(0, n - 1).long()


@torch.no_grad()
def cast(triangles: torch.Tensor, c2w: torch.Tensor, origins: torch.Tensor, dirs: torch.Tensor,
         grid: tuple[int, int], accept=None, near: float = 1e-6, max_pairs: int = 1 << 22):
    """Nearest accepted hit of every ray.

    Args:
        triangles: ``[T, 3, 3]`` world vertices.
        c2w: ``[4, 4]`` camera-to-world (OpenGL axes); the rays start at its centre.
        origins, dirs: ``[R, 3]`` rays (``dirs`` need not be unit; ``t`` is in their units).
        grid: ``(gw, gh)`` bins (e.g. the image size: one pixel's sub-samples per bin).
        accept: ``accept(tri [M], b1 [M], b2 [M]) -> [M] bool`` or None (accept every hit).
        near: hits at ``t <= near`` are ignored.
        max_pairs: ray-triangle tests per chunk (memory).
    Returns: ``(tri [R] int64, -1 where no hit; t [R], inf where none; b1 [R]; b2 [R])``.
    """
    dev = dirs.device
    R, T = dirs.shape[0], triangles.shape[0]
    best_t = torch.full((R,), float("inf"), device=dev)
    best_tri = torch.full((R,), -1, dtype=torch.long, device=dev)
    best_b = torch.zeros(R, 2, device=dev)
    if R == 0 or T == 0:
        return best_tri, best_t, best_b[:, 0], best_b[:, 1]
    rot, eye = c2w[:3, :3].to(dev).float(), c2w[:3, 3].to(dev).float()
    dc = dirs @ rot
    fwd = -dc[:, 2]
    ok_ray = fwd > 1e-9
    if not bool(ok_ray.any()):
        return best_tri, best_t, best_b[:, 0], best_b[:, 1]
    rx = torch.where(ok_ray, dc[:, 0] / fwd.clamp(min=1e-9), torch.zeros_like(fwd))
    ry = torch.where(ok_ray, dc[:, 1] / fwd.clamp(min=1e-9), torch.zeros_like(fwd))
    gw, gh = int(grid[0]), int(grid[1])
    x0, y0 = float(rx[ok_ray].min()), float(ry[ok_ray].min())
    sx = max(float(rx[ok_ray].max()) - x0, 1e-9) / gw
    sy = max(float(ry[ok_ray].max()) - y0, 1e-9) / gh
    ray_bin = _bins_of(ry, y0, sy, gh) * gw + _bins_of(rx, x0, sx, gw)
    ray_bin = torch.where(ok_ray, ray_bin, torch.full_like(ray_bin, gw * gh))  # dropped rays: a spare bin
    order = torch.argsort(ray_bin, stable=True)
    count = torch.bincount(ray_bin, minlength=gw * gh + 1)[:gw * gh]
    start = torch.cumsum(count, 0) - count

    # triangles -> bin rectangles
    pc = (triangles.to(dev).float() - eye) @ rot  # [T, 3, 3] camera axes
    z = -pc[..., 2]
    front = (z > near).all(1)
    straddle = (z > near).any(1) & ~front
    zs = z.clamp(min=near)
    px, py = pc[..., 0] / zs, pc[..., 1] / zs
    pad_x, pad_y = 1e-4 * sx, 1e-4 * sy
    bx0 = _bins_of(px.amin(1) - pad_x, x0, sx, gw)
    bx1 = _bins_of(px.amax(1) + pad_x, x0, sx, gw)
    by0 = _bins_of(py.amin(1) - pad_y, y0, sy, gh)
    by1 = _bins_of(py.amax(1) + pad_y, y0, sy, gh)
    inside = (px.amax(1) + pad_x >= x0) & (px.amin(1) - pad_x <= x0 + gw * sx) & \
             (py.amax(1) + pad_y >= y0) & (py.amin(1) - pad_y <= y0 + gh * sy)
    full = straddle
    bx0 = torch.where(full, torch.zeros_like(bx0), bx0)
    by0 = torch.where(full, torch.zeros_like(by0), by0)
    bx1 = torch.where(full, torch.full_like(bx1, gw - 1), bx1)
    by1 = torch.where(full, torch.full_like(by1, gh - 1), by1)
    live = ((front & inside) | straddle).nonzero()[:, 0]
    if live.numel() == 0:
        return best_tri, best_t, best_b[:, 0], best_b[:, 1]
    bx0, bx1, by0, by1 = bx0[live], bx1[live], by0[live], by1[live]
    # rays per triangle rectangle, from a summed-area table of the bin counts
    sat = torch.zeros(gh + 1, gw + 1, dtype=torch.long, device=dev)
    sat[1:, 1:] = count.reshape(gh, gw).cumsum(0).cumsum(1)
    cost = sat[by1 + 1, bx1 + 1] - sat[by0, bx1 + 1] - sat[by1 + 1, bx0] + sat[by0, bx0]
    csum = torch.cumsum(cost, 0)
    a = 0
    L = live.shape[0]
    while a < L:
        base = int(csum[a - 1]) if a else 0
        b = int(torch.searchsorted(csum, torch.tensor(base + max_pairs, device=dev), right=True))
        b = min(L, max(b, a + 1))
        _chunk(triangles, live[a:b], bx0[a:b], bx1[a:b], by0[a:b], by1[a:b], gw, order, count, start,
               origins, dirs, accept, near, best_t, best_tri, best_b)
        a = b
    return best_tri, best_t, best_b[:, 0], best_b[:, 1]


def _chunk(triangles, tri, bx0, bx1, by0, by1, gw, order, count, start, origins, dirs, accept, near,
           best_t, best_tri, best_b):
    """Test the triangles ``tri`` against the rays of their bin rectangles; update the bests."""
    dev = dirs.device
    w, h = bx1 - bx0 + 1, by1 - by0 + 1
    nb = w * h
    ti = torch.repeat_interleave(torch.arange(tri.shape[0], device=dev), nb)
    j = torch.arange(ti.shape[0], device=dev) - torch.repeat_interleave(torch.cumsum(nb, 0) - nb, nb)
    bins = (by0[ti] + j // w[ti]) * gw + bx0[ti] + j % w[ti]
    c = count[bins]
    pi = torch.repeat_interleave(torch.arange(bins.shape[0], device=dev), c)
    if pi.numel() == 0:
        return
    k = torch.arange(pi.shape[0], device=dev) - torch.repeat_interleave(torch.cumsum(c, 0) - c, c)
    ray = order[start[bins[pi]] + k]
    t_id = tri[ti[pi]]
    p = triangles[t_id].float()
    t, b1, b2 = ray_triangle(origins[ray].float(), dirs[ray].float(), p[:, 0], p[:, 1], p[:, 2])
    hit = (b1 >= 0) & (b2 >= 0) & (b1 + b2 <= 1) & (t > near) & torch.isfinite(t)
    idx = hit.nonzero()[:, 0]
    if idx.numel() == 0:
        return
    ray, t_id, t, b1, b2 = ray[idx], t_id[idx], t[idx], b1[idx], b2[idx]
    if accept is not None:
        keep = accept(t_id, b1, b2).nonzero()[:, 0]
        ray, t_id, t, b1, b2 = ray[keep], t_id[keep], t[keep], b1[keep], b2[keep]
    if ray.numel() == 0:
        return
    tmin = torch.full_like(best_t, float("inf")).scatter_reduce(0, ray, t, reduce="amin")
    at_min = t == tmin[ray]
    big = torch.iinfo(torch.long).max
    tri_min = torch.full_like(best_tri, big).scatter_reduce(0, ray[at_min], t_id[at_min], reduce="amin")
    win = (at_min & (t_id == tri_min[ray])).nonzero()[:, 0]
    ray, t_id, t, b1, b2 = ray[win], t_id[win], t[win], b1[win], b2[win]
    better = (t < best_t[ray]) | ((t == best_t[ray]) & (t_id < best_tri[ray]))
    ray, t_id, t, b1, b2 = ray[better], t_id[better], t[better], b1[better], b2[better]
    best_t[ray] = t
    best_tri[ray] = t_id
    best_b[ray] = torch.stack([b1, b2], -1)
