"""Plain-torch ray / quad search: the reference of the compiled tracer (csrc/trace.c) and the path
where it is unavailable (no C compiler, CUDA). Same outputs as :func:`native.trace`; see
:func:`heritage_nerf.functional.quads.trace` for the geometry and the conventions.
"""

from __future__ import annotations

import torch

from heritage_nerf.functional.quads import flat_index, ray_triangle, triangle_corner_cells_reference


def _cells_on_rays(o, d, t_near, t_far, res):
    """All cells each ray crosses inside ``[t_near, t_far)``: ``(ray, cell_ijk, t0, t1)`` packed."""
    R = o.shape[0]
    planes = torch.arange(res + 1, device=o.device, dtype=o.dtype)
    with torch.no_grad():
        safe_d = torch.where(d.abs() > 1e-12, d, torch.full_like(d, 1e-12))
        tc = (planes[None, None, :] - o[:, :, None]) / safe_d[:, :, None]  # [R, 3, N+1]
        tc = tc.reshape(R, -1)
        inside = (tc > t_near[:, None]) & (tc < t_far[:, None])
        tc = torch.where(inside, tc, torch.full_like(tc, float("inf")))
        ts = torch.cat([t_near[:, None], tc, t_far[:, None]], dim=1).sort(dim=1).values
        ts = torch.where(torch.isinf(ts), t_far[:, None].expand_as(ts), ts)
        t0, t1 = ts[:, :-1], ts[:, 1:]
        seg = t1 > t0
        mid = 0.5 * (t0 + t1)
        p = o[:, None, :] + mid[..., None] * d[:, None, :]
        ijk = p.floor().long()
        seg &= ((ijk >= 0) & (ijk < res)).all(-1)
        ray = torch.arange(R, device=o.device)[:, None].expand_as(t0)
        return ray[seg], ijk[seg], t0[seg], t1[seg]


def trace_reference(origins, dirs, t_near, t_far, verts, occupancy, res: int, cap: int = 1024,
                    chunk: int = 256, quad_mask: torch.Tensor | None = None):
    """Plain-torch version of the compiled search: same outputs as :func:`native.trace`."""
    if quad_mask is not None and quad_mask.numel() == 0:
        quad_mask = None
    dev = origins.device
    R = origins.shape[0]
    out_ray, out_qt, out_cell, out_t = [], [], [], []
    eye = torch.eye(3, dtype=torch.long, device=dev)
    n3 = res ** 3
    with torch.no_grad():
        for s in range(0, R, chunk):
            o, d = origins[s:s + chunk].float(), dirs[s:s + chunk].float()
            ray, ijk, t0, t1 = _cells_on_rays(o, d, t_near[s:s + chunk].float(), t_far[s:s + chunk].float(), res)
            cf = flat_index(ijk, res)
            keep = occupancy[cf].bool()
            ray, ijk, t0, t1, cf = ray[keep], ijk[keep], t0[keep], t1[keep], cf[keep]
            for a in range(3):
                u, v = (a + 1) % 3, (a + 2) % 3
                for du in (0, 1):
                    for dv in (0, 1):
                        q = ijk - du * eye[u] - dv * eye[v]
                        ok = (q[:, u] >= 0) & (q[:, v] >= 0) & (q[:, u] <= res - 2) & (q[:, v] <= res - 2)
                        quad = a * n3 + flat_index(q.clamp(0, res - 1), res)
                        if quad_mask is not None:
                            ok = ok & quad_mask[quad]
                        for tri in (0, 1):
                            qt = 2 * quad + tri
                            vc = triangle_corner_cells_reference(qt, res).clamp(0, n3 - 1)  # invalid: masked by ok
                            p = verts[vc]  # [M, 3, 3]
                            t, b1, b2 = ray_triangle(o[ray], d[ray], p[:, 0], p[:, 1], p[:, 2])
                            hit = ok & (b1 >= 0) & (b1 <= 1) & (b2 >= 0) & (b1 + b2 <= 1) & (t >= t0) & (t < t1)
                            out_ray.append(ray[hit] + s)
                            out_qt.append(qt[hit])
                            out_cell.append(cf[hit])
                            out_t.append(t[hit])
        ray = torch.cat(out_ray) if out_ray else torch.zeros(0, dtype=torch.long, device=dev)
        qt = torch.cat(out_qt) if out_qt else torch.zeros(0, dtype=torch.long, device=dev)
        cell = torch.cat(out_cell) if out_cell else torch.zeros(0, dtype=torch.long, device=dev)
        t = torch.cat(out_t) if out_t else torch.zeros(0, device=dev)
        return _pad_by_ray(ray, qt, cell, t, R, cap)


def _pad_by_ray(ray, qt, cell, t, R, cap):
    """Packed hits -> rows per ray sorted by depth, at most ``cap`` each (native layout)."""
    dev = t.device
    order = torch.argsort(t, stable=True)  # by depth, then (stable) by ray: a lexicographic sort
    order = order[torch.argsort(ray[order], stable=True)]
    ray, qt, cell, t = ray[order], qt[order], cell[order], t[order]
    count = torch.bincount(ray, minlength=R)
    start = torch.cumsum(count, 0) - count
    pos = torch.arange(ray.shape[0], device=dev) - start[ray]
    over = int((count > cap).sum())
    keep = pos < cap
    k = int(min(cap, int(count.max()) if R and ray.numel() else 0))
    out_qt = torch.zeros(R, k, dtype=torch.int32, device=dev)
    out_cell = torch.zeros(R, k, dtype=torch.int32, device=dev)
    out_t = torch.zeros(R, k, dtype=torch.float32, device=dev)
    out_qt[ray[keep], pos[keep]] = qt[keep].int()
    out_cell[ray[keep], pos[keep]] = cell[keep].int()
    out_t[ray[keep], pos[keep]] = t[keep].float()
    return out_qt, out_cell, out_t, count.clamp(max=cap).int(), over
