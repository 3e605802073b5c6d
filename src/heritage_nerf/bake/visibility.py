"""Which quads the asset keeps: the first opaque hit of some ray from the baking cameras.

The binary model renders a ray with its first opaque hit (binary opacity at the hit's nearest
texel, as ``FeatureMesh.render(binary=True, quantize=True)``), so a quad that is never the first
opaque hit of any ray is never seen and is dropped. Rays: every sub-pixel of every training
camera (the viewer's supersampling), plus, for object scenes, cameras on a sphere around the
object (the back of an object must not be cut away where the training views are sparse).

Counts reported (all in quads):

- ``candidates``: valid quads of the grid with at least one of their four cells in the model's
  search grid (``occupancy_binary`` once opacity is frozen, else ``occupancy``) -- every quad a
  ray could hit;
- ``hit``: candidates hit by at least one baking ray (opaque or not);
- ``kept``: quads that are the first opaque hit of at least one baking ray.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from heritage_nerf.bake.textures import quad_corners, snap, texel_points
from heritage_nerf.functional import quads
from heritage_nerf.models.views import Camera, camera_ray_batch


@dataclass
class Visibility:
    """Result of :func:`find_visible`."""

    kept: torch.Tensor
    """``[Q]`` int64 sorted ids of the kept quads."""
    candidates: int
    hit: int
    views: int
    """Cameras traced."""
    rays: int
    """Rays traced (sub-pixels included)."""
    overflow: int
    """Rays whose hits were cut at the model's ``max_hits``."""


def search_grid(model) -> torch.Tensor:
    """``[N^3]`` bool: the cells the shipped (binary) model searches."""
    return model.occupancy_binary if model.occupancy_binary.numel() else model.occupancy


def candidate_mask(occupancy: torch.Tensor, res: int) -> torch.Tensor:
    """``[3 N^3]`` bool over quad ids: valid quads touching an occupied cell.

    Quad ``(a, c)`` joins the vertices of cells ``c, c+e_u, c+e_u+e_v, c+e_v`` and is valid when
    ``c_u, c_v <= N-2`` (functional/quads).
    """
    n = res
    occ = occupancy.reshape(n, n, n).bool()
    out = torch.zeros(3, n, n, n, dtype=torch.bool, device=occ.device)
    for a in range(3):
        u, v = (a + 1) % 3, (a + 2) % 3
        sl = [slice(None)] * 3
        sl[u] = slice(0, n - 1)
        sl[v] = slice(0, n - 1)
        acc = torch.zeros_like(occ[tuple(sl)])
        for du in (0, 1):
            for dv in (0, 1):
                s2 = [slice(None)] * 3
                s2[u] = slice(du, n - 1 + du)
                s2[v] = slice(dv, n - 1 + dv)
                acc |= occ[tuple(s2)]
        out[a][tuple(sl)] = acc
    return out.reshape(-1)


def look_at(eye: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``[4, 4]`` camera-to-world (OpenGL axes: the camera looks along -z) at ``eye`` facing
    ``target``; the up hint is +z, or +y when looking along z."""
    z = eye - target
    z = z / z.norm()
    up = torch.tensor([0.0, 0.0, 1.0]) if abs(float(z[2])) < 0.99 else torch.tensor([0.0, 1.0, 0.0])
    x = torch.linalg.cross(up, z)
    x = x / x.norm()
    y = torch.linalg.cross(z, x)
    c2w = torch.eye(4)
    c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3] = x, y, z, eye
    return c2w


def sphere_cameras(centre: torch.Tensor, radius: float, template: Camera, n: int) -> list[Camera]:
    """``n`` cameras on a Fibonacci sphere of ``radius`` around ``centre``, looking at it, with
    the intrinsics and size of ``template``."""
    cams = []
    golden = math.pi * (3.0 - math.sqrt(5.0))
    centre = torch.as_tensor(centre, dtype=torch.float32).cpu()
    for i in range(n):
        z = 1.0 - 2.0 * (i + 0.5) / n
        r = math.sqrt(max(0.0, 1.0 - z * z))
        d = torch.tensor([r * math.cos(golden * i), r * math.sin(golden * i), z])
        cams.append(Camera(look_at(centre + radius * d, centre), template.intrinsics.float().cpu(),
                           template.width, template.height))
    return cams


@torch.no_grad()
def first_opaque(model, origins: torch.Tensor, dirs: torch.Tensor, window: int = 4,
                 macro: torch.Tensor | None = None):
    """First opaque hit of world rays ``origins, dirs [R, 3]`` (unit ``dirs``) on the binary model.

    Hits are examined in depth order in growing windows (``window``, then twice as many, ...),
    and only for rays still without an opaque hit: most rays stop at their first few hits.
    ``macro``: unused (the model caches its search grid's block occupancy itself).

    Returns: ``(first [R] int64 quad id or -1, hit [M] int64 quad ids of every hit (repeats),
    overflow)``.
    """
    dev = origins.device
    h = model.trace_rays(origins, dirs, search_grid(model))
    R, K = origins.shape[0], h.K
    # per-ray layout [R, K] of hit codes and of the segment each hit was found on
    valid = torch.zeros(R * K, dtype=torch.bool, device=dev).index_fill_(0, h.lin, True).reshape(R, K)
    qt = torch.zeros(R * K, dtype=torch.long, device=dev).index_copy_(0, h.lin, h.qt).reshape(R, K)
    sg = torch.zeros(R * K, dtype=torch.long, device=dev).index_copy_(0, h.lin, h.seg).reshape(R, K)
    og, dg = h.segments.og, h.segments.dg
    first = torch.full((R,), -1, dtype=torch.long, device=dev)
    hit = h.qt // 2
    open_ = torch.ones(R, dtype=torch.bool, device=dev)
    k0 = 0
    while k0 < K:
        k1 = min(K, k0 + window)
        rk = (valid[:, k0:k1] & open_[:, None]).nonzero()
        if rk.numel():
            ri, pos = rk[:, 0], rk[:, 1] + k0
            qt_h, s_h = qt[ri, pos], sg[ri, pos]
            opaque = _opaque(model, og.index_select(0, s_h), dg.index_select(0, s_h), qt_h)
            best = torch.full((R,), K, dtype=torch.long, device=dev)
            best = best.scatter_reduce(0, ri[opaque], pos[opaque], reduce="amin")
            win = (opaque & (pos == best[ri])).nonzero()[:, 0]
            first[ri[win]] = qt_h[win] // 2
            open_ &= best == K
        k0, window = k1, 2 * window
        if not bool((valid[:, k0:] & open_[:, None]).any()):
            break
    return first, hit, h.overflow


def _opaque(model, og: torch.Tensor, dg: torch.Tensor, qt_h: torch.Tensor) -> torch.Tensor:
    """``[M]`` bool: binary opacity at the nearest texel of hits ``qt_h`` of grid rays ``og, dg``."""
    q = qt_h // 2
    corners = quad_corners(model, q)
    tri1 = (qt_h % 2).bool()[:, None]
    p1 = torch.where(tri1, corners[:, 2], corners[:, 1])  # T0 = (V00, V10, V11), T1 = (V00, V11, V01)
    p2 = torch.where(tri1, corners[:, 3], corners[:, 2])
    _, b1, b2 = quads.ray_triangle(og, dg, corners[:, 0], p1, p2)
    s, t = snap(*quads.quad_st(qt_h % 2, b1, b2), model.cfg.patch)
    cell, frac = texel_points(model, q, s, t, corners)
    return model.alpha_at(cell, frac) > 0.5  # what render() computes (the frozen table once frozen)


@torch.no_grad()
def find_visible(model, cameras: list[Camera], supersample: int = 2, chunk: int = 1 << 15,
                 progress=None) -> Visibility:
    """Trace every sub-pixel ray of ``cameras`` and collect the first-opaque quads.

    Args:
        model: the trained FeatureMesh (its device is used).
        cameras: baking cameras.
        supersample: sub-samples per pixel side (the viewer's).
        chunk: rays traced at once (memory: the trace holds ``[chunk, hits per ray]``).
        progress: optional ``progress(done_views, total_views)``.
    """
    dev = model.table.device
    n = model.res
    kept = torch.zeros(3 * n ** 3, dtype=torch.bool, device=dev)
    hit = torch.zeros_like(kept)
    rays = overflow = 0
    macro = quads.macro_occupancy(search_grid(model), n, quads.macro_block(n))
    for i, cam in enumerate(cameras):
        o, d = camera_ray_batch(cam, dev, supersample)
        for a in range(0, o.shape[0], chunk):
            first, h, over = first_opaque(model, o[a:a + chunk], d[a:a + chunk], macro=macro)
            kept[first[first >= 0]] = True
            hit[h] = True
            overflow += int(over)
        rays += o.shape[0]
        if progress:
            progress(i + 1, len(cameras))
    cand = candidate_mask(search_grid(model), n)
    return Visibility(kept.nonzero()[:, 0].cpu(), int(cand.sum()), int(hit.sum()), len(cameras), rays, overflow)
