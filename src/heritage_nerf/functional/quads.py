"""The quad grid: vertex positions, quad indexing, and exact ray / quad intersection.

Geometry (all in *grid units*: cell ``(i, j, k)`` spans ``[i, i+1] x [j, j+1] x [k, k+1]``):

- each of the ``N^3`` cells owns one vertex, its centre plus an offset in ``(-0.5, 0.5)^3``;
- a quad of axis ``a`` with corner cell ``c`` joins the vertices of cells
  ``c, c+e_u, c+e_u+e_v, c+e_v`` (``u = (a+1) % 3``, ``v = (a+2) % 3``), i.e. it is the face dual
  to the grid edge along ``a`` shared by those four cells; it is valid when ``c_u, c_v <= N-2``;
- quad id = ``a * N^3 + flat(c)`` with ``flat(i, j, k) = (i*N + j)*N + k``; a hit also says which
  triangle, ``qt = 2 * quad_id + tri``, with ``T0 = (V00, V10, V11)`` and ``T1 = (V00, V11, V01)``;
- the quad's own coordinates ``(s, t)`` in ``[0, 1]^2`` run along ``V00 -> V10`` and
  ``V00 -> V01``; on T0 ``(s, t) = (b1 + b2, b2)``, on T1 ``(s, t) = (b1, b1 + b2)``, where
  ``(b1, b2)`` are the barycentrics of the triangle's 2nd and 3rd vertex. Texel patches (baking)
  and the viewer use the same ``(s, t)``.

The discrete search (which triangles a ray hits, in depth order, skipping unoccupied cells) is
done by :func:`trace` -- the compiled kernel when available, else the plain-torch
:func:`heritage_nerf.functional.trace_reference.trace_reference`.
Gradients to the vertex offsets come from :func:`ray_triangle`, which recomputes the found hits
differentiably.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from heritage_nerf.functional import native

# Offsets are clamped just inside the cell so that a quad provably stays inside its four cells,
# which is what makes the per-cell search exact.
OFFSET_LIMIT = 0.5 - 1e-4


def flat_index(ijk: torch.Tensor, res: int) -> torch.Tensor:
    """``[..., 3]`` integer cell coords -> ``[...]`` flat index ``(i*N + j)*N + k``."""
    return (ijk[..., 0] * res + ijk[..., 1]) * res + ijk[..., 2]


def unflatten_index(idx: torch.Tensor, res: int) -> torch.Tensor:
    """``[...]`` flat cell index -> ``[..., 3]`` integer coords."""
    return torch.stack([idx // (res * res), (idx // res) % res, idx % res], dim=-1)


def cell_centres(res: int, device=None) -> torch.Tensor:
    """``[N^3, 3]`` float32 centres of all cells in grid units, in flat order."""
    r = torch.arange(res, device=device, dtype=torch.float32) + 0.5
    g = torch.stack(torch.meshgrid(r, r, r, indexing="ij"), dim=-1)
    return g.reshape(-1, 3)


def vertex_positions(offsets: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
    """Vertex of every cell: ``centres [V, 3] + clamp(offsets [V, 3])`` (grid units)."""
    return centres + offsets.clamp(-OFFSET_LIMIT, OFFSET_LIMIT)


def quad_corner_cells(quad_id: torch.Tensor, res: int) -> torch.Tensor:
    """``[M]`` quad ids -> ``[M, 4]`` flat cells of its vertices ``V00, V10, V11, V01``.

    On the CPU the compiled kernel (which also refuses, with IndexError, ids that are no quad of
    the grid); elsewhere :func:`quad_corner_cells_reference`."""
    if quad_id.device.type == "cpu" and native.available():
        return native.corner_cells(quad_id.reshape(-1), res, triangles=False)
    return quad_corner_cells_reference(quad_id, res)


def quad_corner_cells_reference(quad_id: torch.Tensor, res: int) -> torch.Tensor:
    """Plain-torch :func:`quad_corner_cells` (no validity check)."""
    n3 = res ** 3
    axis = quad_id // n3
    c = unflatten_index(quad_id % n3, res)
    eye = torch.eye(3, dtype=c.dtype, device=c.device)
    eu = eye[(axis + 1) % 3]
    ev = eye[(axis + 2) % 3]
    corners = torch.stack([c, c + eu, c + eu + ev, c + ev], dim=1)
    return flat_index(corners, res)


def triangle_corner_cells(qt: torch.Tensor, res: int) -> torch.Tensor:
    """``[M]`` hit codes ``2*quad+tri`` -> ``[M, 3]`` flat cells of the triangle's vertices
    (compiled on the CPU, as :func:`quad_corner_cells`)."""
    if qt.device.type == "cpu" and native.available():
        return native.corner_cells(qt.reshape(-1), res, triangles=True)
    return triangle_corner_cells_reference(qt, res)


def triangle_corner_cells_reference(qt: torch.Tensor, res: int) -> torch.Tensor:
    """Plain-torch :func:`triangle_corner_cells` (no validity check)."""
    quad = quad_corner_cells_reference(qt // 2, res)
    tri = (qt % 2).bool()
    t0 = quad[:, [0, 1, 2]]
    t1 = quad[:, [0, 2, 3]]
    return torch.where(tri[:, None], t1, t0)


def ray_triangle(o: torch.Tensor, d: torch.Tensor, p0: torch.Tensor, p1: torch.Tensor,
                 p2: torch.Tensor, eps: float = 1e-12):
    """Möller–Trumbore intersection, differentiable in every input.

    Args: ``o, d, p0, p1, p2``: ``[M, 3]``.
    Returns: ``(t, b1, b2)`` each ``[M]``: hit ``o + t d = p0 + b1 (p1-p0) + b2 (p2-p0)``.
        Rays parallel to the triangle get ``t = inf``. Callers check the barycentric range.
    """
    e1 = p1 - p0
    e2 = p2 - p0
    pv = torch.cross(d, e2, dim=-1)
    det = (e1 * pv).sum(-1)
    ok = det.abs() > eps
    inv = 1.0 / torch.where(ok, det, torch.ones_like(det))
    s = o - p0
    b1 = (s * pv).sum(-1) * inv
    q = torch.cross(s, e1, dim=-1)
    b2 = (d * q).sum(-1) * inv
    t = (e2 * q).sum(-1) * inv
    t = torch.where(ok, t, torch.full_like(t, float("inf")))
    return t, b1, b2


def quad_st(tri: torch.Tensor, b1: torch.Tensor, b2: torch.Tensor):
    """Quad coordinates ``(s, t)`` ``[M]`` from the triangle index and its barycentrics."""
    tri = tri.bool()
    s = torch.where(tri, b1, b1 + b2)
    t = torch.where(tri, b1 + b2, b2)
    return s, t


def quad_point(corners: torch.Tensor, s: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Point at ``(s, t)`` on quads with vertices ``corners [M, 4, 3]`` (V00, V10, V11, V01).

    Piecewise linear over the two triangles, the inverse of :func:`quad_st`: on T0 (``s >= t``)
    ``p = V00 + (s - t)(V10 - V00) + t (V11 - V00)``; on T1 ``p = V00 + s (V11 - V00) + (t - s)(V01 - V00)``.
    """
    v00, v10, v11, v01 = corners.unbind(1)
    on_t0 = (s >= t)[:, None]
    s_, t_ = s[:, None], t[:, None]
    p0 = v00 + (s_ - t_) * (v10 - v00) + t_ * (v11 - v00)
    p1 = v00 + s_ * (v11 - v00) + (t_ - s_) * (v01 - v00)
    return torch.where(on_t0, p0, p1)


def patch_point(qt: torch.Tensor, s: torch.Tensor, t: torch.Tensor, offsets: torch.Tensor, res: int):
    """Cell and in-cell position of the points at quad coordinates ``(s, t)`` ``[M]`` of the
    quads of hit codes ``qt [M]`` (no gradients: texel points are where features are read).

    Returns: ``(cell [M, 3] int64, frac [M, 3])``.
    """
    with torch.no_grad():
        vc = quad_corner_cells(qt // 2, res).reshape(-1)
        centre = unflatten_index(vc, res).to(offsets.dtype) + 0.5
        corners = vertex_positions(offsets.detach().index_select(0, vc), centre).reshape(-1, 4, 3)
        x = quad_point(corners, s, t)
        cijk = x.floor().long().clamp(0, res - 1)
        return cijk, (x - cijk).clamp(0, 1)


def texel_point(qt: torch.Tensor, b1: torch.Tensor, b2: torch.Tensor, offsets: torch.Tensor, res: int,
                patch: int):
    """Nearest texel centre of each hit's quad patch (what baking stores, no gradients).

    Args: ``qt [M]`` hit codes, ``b1, b2 [M]`` their barycentrics (:func:`hit_geometry`),
        ``offsets [N^3, 3]``, ``patch`` texels per side.
    Returns: ``(cell [M, 3] int64, frac [M, 3])``: the texel point's cell and position inside it.
    """
    m = patch - 1
    s, t = quad_st(qt % 2, b1.detach(), b2.detach())
    s = torch.round(s.clamp(0, 1) * m) / m
    t = torch.round(t.clamp(0, 1) * m) / m
    return patch_point(qt, s, t, offsets, res)


def bilinear_texels(qt: torch.Tensor, b1: torch.Tensor, b2: torch.Tensor, patch: int):
    """The four texel centres of its quad's patch around each hit, and their bilinear weights.

    Texel ``k`` of a side sits at ``k / (P - 1)``; a hit at ``x = s (P - 1)`` reads texels
    ``k0 = min(floor(x), P - 2)`` and ``k0 + 1`` with weights ``1 - (x - k0)`` and ``x - k0``
    (the same in ``t``), so the four never leave the patch, and the nearest texel
    (``round(x)``, what the opacity is read at) is one of them.

    Args: ``qt [M]`` hit codes, ``b1, b2 [M]`` barycentrics, ``patch`` texels per side (>= 2).
    Returns: ``(s [M, 4], t [M, 4], w [M, 4])``: quad coordinates of texels (k0, l0),
        (k0+1, l0), (k0, l0+1), (k0+1, l0+1) and weights summing to 1 (no gradients).
    """
    m = patch - 1
    with torch.no_grad():
        s, t = quad_st(qt % 2, b1.detach(), b2.detach())
        x, y = s.clamp(0, 1) * m, t.clamp(0, 1) * m
        k0 = x.floor().clamp(max=m - 1)
        l0 = y.floor().clamp(max=m - 1)
        wx, wy = x - k0, y - l0
        ks = torch.stack([k0, k0 + 1, k0, k0 + 1], 1) / m
        ls = torch.stack([l0, l0, l0 + 1, l0 + 1], 1) / m
        w = torch.stack([(1 - wx) * (1 - wy), wx * (1 - wy), (1 - wx) * wy, wx * wy], 1)
        return ks, ls, w


def candidate_quads(occupancy: torch.Tensor, res: int) -> torch.Tensor:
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


def hit_geometry(qt: torch.Tensor, cell: torch.Tensor, ray: torch.Tensor, og: torch.Tensor,
                 dg: torch.Tensor, offsets: torch.Tensor, res: int, sink=None):
    """Exact geometry of found hits, differentiable in the vertex offsets and in the rays
    (``og``, ``dg``: camera-pose refinement).

    Args:
        qt, cell, ray: ``[M]`` int64 hit code, flat cell holding the hit, and ray index.
        og, dg: ``[R, 3]`` rays in grid units.
        offsets: ``[N^3, 3]`` vertex offsets (the parameter).
        sink: a :class:`~heritage_nerf.functional.rowgrad.RowGrad` for the offsets' gradient
            (None: ordinary autograd).
    Returns: ``(t [M], b1 [M], b2 [M], frac [M, 3])``: ray distance, barycentrics of the
        triangle's 2nd and 3rd vertex, and the hit's position inside ``cell`` (clamped to [0, 1]).
    """
    if offsets.device.type == "cpu" and native.available():
        t, b, frac = _HitGeometry.apply(offsets, qt.contiguous(), cell.contiguous(), ray.contiguous(),
                                        og.float().contiguous(), dg.float().contiguous(), res, sink)
        return t, b[:, 0], b[:, 1], frac
    return hit_geometry_reference(qt, cell, ray, og, dg, offsets, res, sink)


def hit_geometry_reference(qt, cell, ray, og, dg, offsets, res: int, sink=None):
    """Plain-torch :func:`hit_geometry`."""
    from heritage_nerf.functional.rowgrad import gather_rows

    vc = triangle_corner_cells(qt, res)
    off = gather_rows(offsets, vc.reshape(-1), sink)
    centre = unflatten_index(vc.reshape(-1), res).to(off.dtype) + 0.5
    p = vertex_positions(off, centre).reshape(-1, 3, 3)
    og_h, dg_h = og.index_select(0, ray), dg.index_select(0, ray)
    t, b1, b2 = ray_triangle(og_h, dg_h, p[:, 0], p[:, 1], p[:, 2])
    x = og_h + t[:, None] * dg_h
    frac = (x - unflatten_index(cell, res)).clamp(0, 1)
    return t, b1, b2, frac


class _HitGeometry(torch.autograd.Function):
    @staticmethod
    def forward(ctx, offsets, qt, cell, ray, og, dg, res, sink):
        off = offsets.detach().contiguous()
        og, dg = og.detach(), dg.detach()
        t, b, frac = native.hits_forward(off, OFFSET_LIMIT, qt, cell, ray, og, dg, res)
        ctx.save_for_backward(off, qt, cell, ray, og, dg, t, b)
        ctx.res, ctx.sink = res, sink
        ctx.mark_non_differentiable(b)
        return t, b, frac

    @staticmethod
    def backward(ctx, g_t, g_b, g_frac):
        off, qt, cell, ray, og, dg, t, b = ctx.saved_tensors
        g_og = g_dg = None
        if ctx.needs_input_grad[4] or ctx.needs_input_grad[5]:
            g_o = native.hits_backward_rays(off, OFFSET_LIMIT, qt, cell, ray, og, dg, ctx.res, t, g_t, g_frac)
            g_o = torch.nan_to_num(g_o)
            if ctx.needs_input_grad[4]:
                g_og = torch.zeros_like(og).index_add_(0, ray, g_o)
            if ctx.needs_input_grad[5]:
                g_dg = torch.zeros_like(dg).index_add_(0, ray, torch.nan_to_num(t, posinf=0.0)[:, None] * g_o)
        if not ctx.needs_input_grad[0]:
            return None, None, None, None, g_og, g_dg, None, None
        if ctx.sink is not None:
            grad, touched, dense = ctx.sink.grad, ctx.sink.touched, None
        else:
            dense = torch.zeros_like(off)
            grad, touched = dense, torch.zeros(off.shape[0], dtype=torch.uint8)
        native.hits_backward(off, OFFSET_LIMIT, qt, cell, ray, og, dg, ctx.res, t, b, g_t, g_frac, grad, touched)
        return dense, None, None, None, g_og, g_dg, None, None


def macro_occupancy(occupancy: torch.Tensor, res: int, block: int) -> torch.Tensor:
    """``[M^3]`` bool: which ``block^3`` blocks of cells hold an occupied cell (``M = ceil(N/block)``).
    The tracer jumps over empty blocks in one step."""
    m = -(-res // block)
    occ = occupancy.reshape(1, 1, res, res, res).float()
    pad = m * block - res
    if pad:
        occ = torch.nn.functional.pad(occ, (0, pad, 0, pad, 0, pad))
    return torch.nn.functional.max_pool3d(occ, block).reshape(-1) > 0


def macro_block(res: int) -> int:
    """Block size for :func:`macro_occupancy`: 16 blocks per axis (at least 2 cells each)."""
    return max(2, res // 16)


def trace(origins, dirs, t_near, t_far, offsets, occupancy, res: int, cap: int = 1024,
          use_native: bool | None = None, macro: torch.Tensor | None = None, cap_hint: int = 0,
          stop=None, seg_ray: torch.Tensor | None = None, packed: bool = False,
          quad_mask: torch.Tensor | None = None, curved: torch.Tensor | None = None):
    """Every hit of rays with the quads in occupied cells, in depth order (no gradients).

    Args:
        origins, dirs: ``[R, 3]`` rays in grid units.
        t_near, t_far: ``[R]`` the part of each ray to search.
        offsets: ``[N^3, 3]`` vertex offsets (grid units, clamped here), occupancy: ``[N^3]`` bool.
        cap: at most this many hits per ray are kept (the nearest).
        macro: optional :func:`macro_occupancy` of ``occupancy`` (block :func:`macro_block`),
            a speed-up of the compiled search only.
        cap_hint: expected most hits of a ray: the compiled search first keeps this many per ray
            (small output rows are much cheaper) and searches the rays that filled them again
            with ``cap``. Same result either way.
        use_native: force (True) or forbid (False) the compiled kernel; default: when available.
        stop: optional :class:`~heritage_nerf.functional.early_stop.StopRule`: each ray keeps
            its hits only up to the one after which it is settled (early ray termination). The
            compiled search stops walking there; the reference trims a full search.
        seg_ray: with ``stop``, ``[R]`` int64 the ray each row belongs to, when rows are
            consecutive segments of fewer rays (contracted spaces); None: one ray per row.
        packed: return the hits flat instead (:class:`PackedHits`), skipping the padded rows.
        quad_mask: optional ``[3 N^3]`` bool by quad id: quads marked False are never hit
            (empty or None: every quad).
        curved: optional ``[N^3]`` bool, with ``stop``: cells where the renderer takes hits on
            world triangles (the rule there: functional/early_stop.keep_prefix ``curved``).

    Returns: ``(qt [R, K] int64, cell [R, K] int64, t [R, K], valid [R, K] bool, overflowed)``,
        or with ``packed`` ``(PackedHits, overflowed)``.
    """
    want = native.available() if use_native is None else use_native
    dev = origins.device
    if want and dev.type == "cpu":
        groups = None
        if stop is not None and seg_ray is not None:
            groups = _group_start(seg_ray)
        first = min(cap, cap_hint) if cap_hint > 0 else cap
        qt, cell, t, count, over = native.trace(origins, dirs, t_near, t_far, offsets, OFFSET_LIMIT,
                                                occupancy, res, first, macro, macro_block(res), stop, groups,
                                                quad_mask, curved)
        if over and first < cap:
            redo = (count >= first).nonzero()[:, 0]
            sub = None
            if groups is not None:  # whole rays: the transmittance runs over all their segments
                sel = torch.zeros(int(seg_ray.max()) + 1, dtype=torch.bool).index_fill_(0, seg_ray[redo], True)
                redo = sel.index_select(0, seg_ray).nonzero()[:, 0]
                sub = _group_start(seg_ray[redo])
            q2, c2, t2, n2, over = native.trace(origins[redo], dirs[redo], t_near[redo], t_far[redo],
                                                offsets, OFFSET_LIMIT, occupancy, res, cap, macro,
                                                macro_block(res), stop, sub, quad_mask, curved)
            k = max(qt.shape[1], q2.shape[1])
            qt, cell, t = (torch.nn.functional.pad(x, (0, k - x.shape[1])) for x in (qt, cell, t))
            qt[redo, :q2.shape[1]], cell[redo, :q2.shape[1]], t[redo, :q2.shape[1]] = q2, c2, t2
            count[redo] = n2
        if packed:
            q, c, row, pos = native.pack_hits(qt, cell, count)
            return PackedHits(q, c, row, pos, count.long(), int(count.max()) if count.numel() else 0), over
    else:
        from heritage_nerf.functional.trace_reference import trace_reference

        verts = vertex_positions(offsets.detach(), cell_centres(res, offsets.device))
        qt, cell, t, count, over = trace_reference(origins, dirs, t_near, t_far, verts, occupancy, res, cap,
                                                   quad_mask=quad_mask)
    k = qt.shape[1]
    valid = torch.arange(k, device=count.device)[None, :] < count[:, None].long()
    qt = torch.where(valid, qt.long(), torch.zeros((), dtype=torch.long))
    cell = torch.where(valid, cell.long(), torch.zeros((), dtype=torch.long))
    t = torch.where(valid, t, torch.zeros((), dtype=t.dtype))
    qt, cell, t, valid = qt.to(dev), cell.to(dev), t.to(dev), valid.to(dev)
    if stop is not None and not (want and dev.type == "cpu"):
        from heritage_nerf.functional import early_stop

        lin = valid.reshape(-1).nonzero()[:, 0]
        seg_h = lin // max(k, 1)
        a = early_stop.field_alpha(stop.field, qt.reshape(-1)[lin], cell.reshape(-1)[lin], seg_h,
                                   origins, dirs, offsets, res)
        alpha = torch.zeros(valid.numel(), device=dev, dtype=a.dtype).index_copy_(0, lin, a).reshape(valid.shape)
        cv = None
        if curved is not None and curved.numel():
            cv = curved.to(dev).index_select(0, cell.reshape(-1)).reshape(valid.shape) & valid
        keep = early_stop.trim_rows(alpha, valid, seg_ray, stop.stop_T, stop.opaque, stop.n_opaque,
                                    stop.min_alpha, cv)
        # close the gaps the dropped hits leave: each kept hit moves to its rank in the row
        n = keep.sum(1)
        dst = (torch.cumsum(keep.long(), 1) - 1).clamp(min=0)
        rows = torch.arange(keep.shape[0], device=dev)[:, None].expand_as(keep)
        qt2, cell2, t2 = torch.zeros_like(qt), torch.zeros_like(cell), torch.zeros_like(t)
        qt2[rows[keep], dst[keep]] = qt[keep]
        cell2[rows[keep], dst[keep]] = cell[keep]
        t2[rows[keep], dst[keep]] = t[keep]
        qt, cell, t = qt2, cell2, t2
        valid = torch.arange(k, device=dev)[None, :] < n[:, None]
    if packed:
        lin = valid.reshape(-1).nonzero()[:, 0]
        kk = max(valid.shape[1], 1)
        n = valid.sum(1)
        return PackedHits(qt.reshape(-1)[lin], cell.reshape(-1)[lin], lin // kk, lin % kk, n,
                          int(n.max()) if n.numel() else 0), over
    return qt, cell, t, valid, over


@dataclass
class PackedHits:
    """Hits of :func:`trace` flat, row by row in depth order (``M`` hits of ``S`` rows)."""

    qt: torch.Tensor
    """``[M]`` int64 triangle codes."""
    cell: torch.Tensor
    """``[M]`` int64 flat cells holding the hits."""
    row: torch.Tensor
    """``[M]`` int64 row (ray or segment) of each hit."""
    pos: torch.Tensor
    """``[M]`` int64 position of each hit in its row."""
    count: torch.Tensor
    """``[S]`` int64 hits per row."""
    width: int
    """Most hits of a row."""


def _group_start(seg_ray: torch.Tensor) -> torch.Tensor:
    """``[G + 1]`` int32 starts of the runs of equal, consecutive values in ``seg_ray [S]``."""
    if seg_ray.numel() == 0:
        return torch.zeros(1, dtype=torch.int32)
    _, counts = torch.unique_consecutive(seg_ray.cpu(), return_counts=True)
    return torch.cat([torch.zeros(1, dtype=torch.long), torch.cumsum(counts, 0)]).to(torch.int32)
