"""Single-resolution spatial hash of grid-vertex features, and trilinear lookup.

Features live at the ``(N+1)^3`` corners of the ``N^3`` cells. Corner ``v`` (integer coords)
maps to a table slot by direct indexing ``v_x + M v_y + M^2 v_z`` (``M = N + 1``) when the table
holds every corner -- one-to-one, as Instant-NGP does whenever the grid fits -- and otherwise by
the spatial hash ``h(v) = (v_x π1 ⊕ v_y π2 ⊕ v_z π3) mod T`` with Instant-NGP's primes,
computed in uint32 arithmetic like the original.
"""

from __future__ import annotations

import torch

from heritage_nerf.functional import native
from heritage_nerf.functional.rowgrad import RowGrad, gather_rows

PRIMES = (1, 2654435761, 805459861)
_MASK32 = 0xFFFFFFFF

# Corner k of a cell is offset (k>>2 & 1, k>>1 & 1, k & 1): x is the slowest bit.
CORNERS = torch.tensor([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)], dtype=torch.long)


def spatial_hash(v: torch.Tensor, table_size: int) -> torch.Tensor:
    """``[..., 3]`` int64 corner coords -> ``[...]`` slots ``(v·π XOR-combined) mod T`` (uint32 wrap)."""
    h = (v[..., 0] * PRIMES[0]) & _MASK32
    h = h ^ ((v[..., 1] * PRIMES[1]) & _MASK32)
    h = h ^ ((v[..., 2] * PRIMES[2]) & _MASK32)
    return h % table_size


def corner_slots(v: torch.Tensor, corners_per_axis: int, table_size: int) -> torch.Tensor:
    """Table slot of corners ``v [..., 3]``: direct when ``M^3 <= T``, hashed otherwise."""
    m = corners_per_axis
    if m ** 3 <= table_size:
        return v[..., 0] + m * (v[..., 1] + m * v[..., 2])
    return spatial_hash(v, table_size)


def trilinear_weights(frac: torch.Tensor) -> torch.Tensor:
    """``[..., 3]`` position inside the cell in [0, 1] -> ``[..., 8]`` weights of CORNERS (sum 1)."""
    c = CORNERS.to(frac.device, frac.dtype)
    w = torch.where(c.bool(), frac[..., None, :], 1 - frac[..., None, :])  # [..., 8, 3]
    return w.prod(-1)


def interpolate(table: torch.Tensor, cell: torch.Tensor, frac: torch.Tensor, res: int,
                sink: RowGrad | None = None) -> torch.Tensor:
    """Trilinear interpolation of the 8 corner features of each point's cell.

    Args:
        table: ``[T, F]`` feature table.
        cell: ``[M, 3]`` int64 cell coords (``0 <= cell < res``).
        frac: ``[M, 3]`` position inside the cell, in [0, 1].
        res: cells per axis N (corners per axis N + 1).
        sink: where the table's gradient goes (row-sparse); None = ordinary autograd.
    Returns: ``[M, F]``.
    """
    if table.device.type == "cpu" and table.dtype == torch.float32 and native.available():
        return _Trilerp.apply(table, cell, frac, res, sink)
    return interpolate_reference(table, cell, frac, res, sink)


def interpolate_reference(table, cell, frac, res: int, sink: RowGrad | None = None) -> torch.Tensor:
    """Plain-torch :func:`interpolate` (the fast path's reference, and the path on CUDA)."""
    M, F = cell.shape[0], table.shape[1]
    corners = cell[:, None, :] + CORNERS.to(cell.device)[None]  # [M, 8, 3]
    slots = corner_slots(corners, res + 1, table.shape[0])
    w = trilinear_weights(frac)  # [M, 8]
    rows = gather_rows(table, slots.reshape(-1), sink).reshape(M, 8, F)
    return (w[..., None] * rows).sum(1)


class _Trilerp(torch.autograd.Function):
    """Fused native interpolation; the table's gradient goes to ``sink`` (or a dense tensor)."""

    @staticmethod
    def forward(ctx, table, cell, frac, res, sink):
        t = table.detach().contiguous()
        cell = cell.contiguous()
        frac = frac.detach().contiguous().float()
        hashed = (res + 1) ** 3 > t.shape[0]
        ctx.save_for_backward(t, cell, frac)
        ctx.res, ctx.hashed, ctx.sink = res, hashed, sink
        return native.trilerp_forward(t, cell, frac, res, hashed)

    @staticmethod
    def backward(ctx, gout):
        t, cell, frac = ctx.saved_tensors
        need_table, _, need_frac = ctx.needs_input_grad[:3]
        gtable = None
        if need_table:
            if ctx.sink is not None:
                native.trilerp_backward(t, cell, frac, ctx.res, ctx.hashed, gout, ctx.sink.grad,
                                        ctx.sink.touched, want_frac=False)
            else:
                gtable = torch.zeros_like(t)
                native.trilerp_backward(t, cell, frac, ctx.res, ctx.hashed, gout, gtable,
                                        torch.zeros(t.shape[0], dtype=torch.uint8), want_frac=False)
        gfrac = native.trilerp_backward(t, cell, frac, ctx.res, ctx.hashed, gout) if need_frac else None
        return gtable, None, gfrac, None, None
