"""What the shipped (binary) model shows a ray: the search grid, the first opaque quad, the
size of a quad in a camera's image, and the lattice of pixels both callers trace.

Used by the bake (which quads to keep, bake/visibility; how densely to sample, bake/sampling) and
by training (how many texels a quad needs, training/texels), so it sits with the model.
"""

from __future__ import annotations

import torch

from heritage_nerf.functional import quads
from heritage_nerf.functional.rays import camera_rays
from heritage_nerf.models.views import Camera

MARGIN_ALPHA = 0.5 - 1e-3
"""The tracer reports no hit clearer than this (a margin below the binary threshold 0.5, against
float differences between its opacity and torch's, as ``stop_rule``'s 0.5 + 1e-3 above)."""


def search_grid(model) -> torch.Tensor:
    """``[N^3]`` bool: the cells the shipped (binary) model searches."""
    return model.occupancy_binary if model.occupancy_binary.numel() else model.occupancy


@torch.no_grad()
def first_opaque(model, origins: torch.Tensor, dirs: torch.Tensor, terminate: bool = True,
                 occupancy: torch.Tensor | None = None):
    """First opaque hit of world rays ``origins, dirs [R, 3]`` (unit ``dirs``) on the binary model.

    ``terminate``: the fast path. The trace uses the binary model's stop rule
    (``model.stop_rule``): the compiled tracer ends a ray after the first hit whose opacity
    exceeds ``0.5 + 1e-3`` and, with ``min_alpha = 0.5 - 1e-3``, does not even report the clearer
    hits in front of it, so only a hit or two per ray reach torch. False traces and reports every
    hit, the reference. Either way the hits reported are evaluated with
    ``model.hit_fields(quantize=True)``, what the binary model shows, and the first with opacity
    above 0.5 wins. Both agree: the tracer's opacity and torch's differ by float rounding only,
    far less than the margins, so the true first opaque hit is always reported and is never
    behind the tracer's stop.

    ``occupancy``: the cells to search (default :func:`search_grid`).

    Returns: ``(first [R] int64 quad id or -1, hit [M] int64 quad ids of the hits reported
    (repeats), overflow)``.
    """
    dev = origins.device
    R = origins.shape[0]
    rule = model.stop_rule(continuous=False, binary=True, quantize=True, min_alpha=MARGIN_ALPHA) if terminate else None
    occ = search_grid(model) if occupancy is None else occupancy
    h = model.trace_rays(origins, dirs, occ, stop=rule, binary=True)
    first = torch.full((R,), -1, dtype=torch.long, device=dev)
    if h.qt.numel() == 0:
        return first, h.qt // 2, h.overflow
    _, _, alpha, _, _ = model.hit_fields(h.qt, h.cell, h.seg, h.segments, origins, dirs, True, False, world=True)
    opaque = alpha > 0.5
    pos = h.lin - h.ray * h.K  # depth rank of each hit in its ray
    best = torch.full((R,), h.K, dtype=torch.long, device=dev)
    best = best.scatter_reduce(0, h.ray[opaque], pos[opaque], reduce="amin")
    win = (opaque & (pos == best.index_select(0, h.ray))).nonzero()[:, 0]
    first[h.ray[win]] = h.qt[win] // 2
    return first, h.qt // 2, h.overflow


def quad_world_corners(model, quad_ids: torch.Tensor) -> torch.Tensor:
    """``[M, 4, 3]`` world corners V00, V10, V11, V01 of quads ``quad_ids [M]``."""
    cells = quads.quad_corner_cells(quad_ids, model.res)
    return model.to_world(model.vertices_of(cells))


def projected_area(world_corners: torch.Tensor, cam: Camera) -> torch.Tensor:
    """``[M]`` area in pixels² of quads ``world_corners [M, 4, 3]`` (V00, V10, V11, V01) in the
    pinhole image of ``cam`` (lens distortion ignored: a size estimate). Quads with a corner
    behind the camera get ``inf`` (they fill the view)."""
    c2w = cam.c2w.to(world_corners)
    p = (world_corners - c2w[:3, 3]) @ c2w[:3, :3]  # camera frame, OpenGL axes (looks along -z)
    depth = -p[..., 2]
    fx, fy, _, _ = cam.intrinsics.to(world_corners).unbind(-1)
    ok = (depth > 1e-9).all(-1)
    d = depth.clamp(min=1e-9)
    x, y = fx * p[..., 0] / d, fy * p[..., 1] / d  # [M, 4] pixels (offsets cancel in the area)
    # half the cross product of the diagonals V11 - V00 and V01 - V10 (any planar quadrilateral)
    a = 0.5 * ((x[:, 2] - x[:, 0]) * (y[:, 3] - y[:, 1]) - (y[:, 2] - y[:, 0]) * (x[:, 3] - x[:, 1])).abs()
    return torch.where(ok, a, torch.full_like(a, float("inf")))


def lattice_uv(cam: Camera, supersample: int, stride: int, device=None, skip: int | None = None) -> torch.Tensor:
    """``[M, 2]`` pixel positions of the sub-pixel centres on a lattice of ``stride`` sub-pixels.

    Sub-pixel column ``i`` (of ``W s``) is at ``x = (i + 0.5) / s``, as ``pixel_grid`` places
    the sub-samples; the lattice takes ``i = o, o + stride, ...`` with ``o = (stride - 1) // 2``
    (the middle of each ``stride``-wide block; the middle sub-pixel when the image is narrower
    than one block), rows alike. ``stride = 1``: every sub-pixel. ``skip``: leave out the points
    of the lattice of that stride (already traced by the pilot).
    """
    s = int(supersample)
    nx, ny = cam.width * s, cam.height * s
    ix = torch.arange(_offset(stride, nx), nx, stride, device=device)
    iy = torch.arange(_offset(stride, ny), ny, stride, device=device)
    gy, gx = torch.meshgrid(iy, ix, indexing="ij")
    gx, gy = gx.reshape(-1), gy.reshape(-1)
    if skip is not None:
        on = ((gx - _offset(skip, nx)) % skip == 0) & ((gy - _offset(skip, ny)) % skip == 0)
        on &= (gx >= _offset(skip, nx)) & (gy >= _offset(skip, ny))
        gx, gy = gx[~on], gy[~on]
    return (torch.stack([gx, gy], dim=-1).float() + 0.5) / s


def lattice_rays(cam: Camera, supersample: int, stride: int, device=None, skip: int | None = None):
    """``(origins, dirs)`` ``[M, 3]`` world rays through :func:`lattice_uv` (distortion included)."""
    uv = lattice_uv(cam, supersample, stride, device, skip)
    n = uv.shape[0]
    c2w = cam.c2w.to(device).float()[None].expand(n, 4, 4)
    k = cam.intrinsics.to(device).float()[None].expand(n, 4)
    dist = None if cam.distortion is None else cam.distortion.to(device).float()[None].expand(n, 4)
    return camera_rays(c2w, k, uv, dist)


def _offset(stride: int, n: int) -> int:
    return (stride - 1) // 2 if stride <= n else (n - 1) // 2
