"""Multi-resolution hash encoding of points (Instant-NGP's encoding), for texture detail.

The feature mesh's corner table gives one feature vector per grid corner: a ``P x P`` texel
patch of a quad then carries little more than the 8 corner vectors of its cell. The texture
branch also reads this encoding of the hit point, so texture resolution no longer depends on
the quad grid.

Levels ``l = 0 .. L-1`` divide the unit cube into ``r_l`` cells per axis, ``r_l`` growing
geometrically from ``base`` to ``finest``. Each level owns ``s_l`` rows of one ``[S, F]`` table
(``s_l = min(T, (r_l + 1)^3)``, rows ``off_l .. off_l + s_l``); corner ``v`` (integers in
``[0, r_l]``) of a level maps to row ``off_l + v_x + (r_l + 1)(v_y + (r_l + 1) v_z)`` where the
level fits (``(r_l + 1)^3 <= T``: coarse levels are one-to-one) and to
``off_l + hash(v) mod s_l`` otherwise (functional/hashgrid.spatial_hash). The encoding of a point
``x`` in ``[0, 1]^3`` is the concatenation over levels of the trilinear interpolation of its
cell's 8 corner rows: ``[M, L F]``.

The compiled path (csrc/multires.c) and :func:`encode_reference` (plain torch, the path on CUDA)
agree to float rounding (tests/functional/test_multires.py). Only the table receives gradients
(row-sparse, through a :class:`~heritage_nerf.functional.rowgrad.RowGrad` sink): the points are
treated as constants -- geometry learns from the opacity branch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from heritage_nerf.functional import native
from heritage_nerf.functional.hashgrid import CORNERS, spatial_hash, trilinear_weights
from heritage_nerf.functional.rowgrad import RowGrad, gather_rows


@dataclass(frozen=True)
class Levels:
    """Layout of a multi-resolution table (module docstring)."""

    res: tuple[int, ...]
    """``r_l``: cells per axis of each level over the unit cube."""
    size: tuple[int, ...]
    """``s_l``: table rows of each level."""
    off: tuple[int, ...]
    """``off_l``: first row of each level."""
    features: int
    """``F``: features per level."""

    @property
    def rows(self) -> int:
        """Rows ``S`` of the whole table."""
        return self.off[-1] + self.size[-1] if self.res else 0

    @property
    def dim(self) -> int:
        """Width ``L F`` of an encoding."""
        return len(self.res) * self.features

    def direct(self, level: int) -> bool:
        """True when the level is indexed one-to-one (it fits its rows)."""
        return (self.res[level] + 1) ** 3 <= self.size[level]


def levels(n_levels: int, features: int, base: int, finest: int, log2_size: int) -> Levels:
    """Geometric levels from ``base`` to ``finest`` cells per axis, at most ``2^log2_size`` rows each.

    ``r_l = floor(base * b^l)`` with ``b = (finest / base)^(1 / (L - 1))`` (one level: ``base``).
    """
    if n_levels < 1 or features < 1 or base < 1 or finest < base:
        raise ValueError(f"bad multi-resolution levels: {n_levels} levels x {features}, {base} -> {finest}")
    T = 1 << log2_size
    growth = (finest / base) ** (1.0 / (n_levels - 1)) if n_levels > 1 else 1.0
    res, size, off = [], [], []
    at = 0
    for level in range(n_levels):
        r = int(math.floor(base * growth ** level + 1e-6))
        s = min(T, (r + 1) ** 3)
        res.append(r)
        size.append(s)
        off.append(at)
        at += s
    return Levels(tuple(res), tuple(size), tuple(off), features)


def encode(table: torch.Tensor, points: torch.Tensor, lv: Levels, sink: RowGrad | None = None) -> torch.Tensor:
    """Multi-resolution encoding ``[M, L F]`` of ``points [M, 3]`` in ``[0, 1]^3`` (clamped).

    ``table [S, F]`` (``lv.rows`` rows); its gradient goes to ``sink`` (row-sparse) when given,
    else through ordinary autograd.
    """
    if table.device.type == "cpu" and table.dtype == torch.float32 and native.available():
        return _Encode.apply(table, points, lv, sink)
    return encode_reference(table, points, lv, sink)


def _level_rows(points: torch.Tensor, lv: Levels, level: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``(rows [M, 8] int64, weights [M, 8])`` of the corners of each point at one level."""
    r = lv.res[level]
    x = points.clamp(0, 1) * r
    cell = x.floor().long().clamp(0, r - 1)
    frac = x - cell
    v = cell[:, None, :] + CORNERS.to(points.device)[None]  # [M, 8, 3]
    if lv.direct(level):
        m = r + 1
        slot = v[..., 0] + m * (v[..., 1] + m * v[..., 2])
    else:
        slot = spatial_hash(v, lv.size[level])
    return slot + lv.off[level], trilinear_weights(frac)


def encode_reference(table: torch.Tensor, points: torch.Tensor, lv: Levels,
                     sink: RowGrad | None = None) -> torch.Tensor:
    """Plain-torch :func:`encode` (the compiled path's reference, and the path on CUDA)."""
    M, F = points.shape[0], lv.features
    out = []
    for level in range(len(lv.res)):
        # the rows come from the detached points, the trilinear weights carry their gradient
        rows, w = _level_rows(points, lv, level)
        vals = gather_rows(table, rows.reshape(-1), sink).reshape(M, 8, F)
        out.append((w[..., None] * vals).sum(1))
    return torch.cat(out, 1) if out else points.new_zeros(M, 0)


class _Encode(torch.autograd.Function):
    @staticmethod
    def forward(ctx, table, points, lv, sink):
        p = points.detach().contiguous().float()
        tab = table.detach().contiguous()
        ctx.save_for_backward(p, tab)
        ctx.lv, ctx.sink, ctx.shape = lv, sink, table.shape
        return native.multires_forward(tab, p, lv)

    @staticmethod
    def backward(ctx, gout):
        p, tab = ctx.saved_tensors
        # the points' gradient (camera-pose refinement moves the points along their rays)
        g_pts = native.multires_backward_points(tab, p, ctx.lv, gout) if ctx.needs_input_grad[1] else None
        if not ctx.needs_input_grad[0]:
            return None, g_pts, None, None
        if ctx.sink is not None:
            native.multires_backward(p, ctx.lv, gout, ctx.sink.grad, ctx.sink.touched)
            return None, g_pts, None, None
        g = torch.zeros(ctx.shape, dtype=torch.float32)
        native.multires_backward(p, ctx.lv, gout, g, torch.zeros(ctx.shape[0], dtype=torch.uint8))
        return g, g_pts, None, None
