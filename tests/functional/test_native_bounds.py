"""The compiled kernels check their indices: an id naming memory beyond a table raises
IndexError instead of reading it (tests once drew quads whose corner cells lie past the grid's
edge, and got a different answer on every run). Also: the compiled corner-cell lookup equals
the plain-torch one on every valid quad of a grid."""

from __future__ import annotations

import pytest
import torch

from heritage_nerf.functional import hashgrid, native, quads

pytestmark = pytest.mark.skipif(not native.available(), reason="native kernels unavailable")
N = 5


def _valid(ids: torch.Tensor, n: int) -> torch.Tensor:
    axis, c = ids // n ** 3, quads.unflatten_index(ids % n ** 3, n)
    cu = c.gather(1, ((axis + 1) % 3)[:, None])[:, 0]
    cv = c.gather(1, ((axis + 2) % 3)[:, None])[:, 0]
    return (cu <= n - 2) & (cv <= n - 2)


def test_corner_cells_match_the_reference_on_every_valid_quad():
    ids = torch.arange(3 * N ** 3)
    ids = ids[_valid(ids, N)]
    assert torch.equal(quads.quad_corner_cells(ids, N), quads.quad_corner_cells_reference(ids, N))
    qt = torch.stack([2 * ids, 2 * ids + 1], 1).reshape(-1)
    assert torch.equal(quads.triangle_corner_cells(qt, N), quads.triangle_corner_cells_reference(qt, N))


@pytest.mark.parametrize("bad", [3 * N ** 3, -1, 0 * N ** 3 + (1 * N + N - 1) * N + 0])  # last: c_u = N-1
def test_ids_outside_the_grid_are_refused(bad):
    ids = torch.tensor([0, bad])
    with pytest.raises(IndexError):
        quads.quad_corner_cells(ids, N)
    with pytest.raises(IndexError):
        quads.triangle_corner_cells(2 * ids, N)
    offsets = torch.zeros(N ** 3, 3)
    og, dg = torch.zeros(1, 3), torch.ones(1, 3)
    with pytest.raises(IndexError):
        quads.hit_geometry(2 * ids, torch.zeros(2, dtype=torch.long), torch.zeros(2, dtype=torch.long), og, dg,
                           offsets, N)


def test_trilerp_and_gather_refuse_out_of_range_indices():
    table = torch.randn((N + 1) ** 3, 4)
    cell = torch.tensor([[0, 0, 0], [N, 0, 0]])  # the second cell is past the grid
    with pytest.raises(IndexError):
        hashgrid.interpolate(table, cell, torch.full((2, 3), 0.5), N)
    with pytest.raises(IndexError):
        native.gather_rows(table, torch.tensor([0, table.shape[0]]))


def test_packed_trace_is_the_padded_one():
    g = torch.Generator().manual_seed(3)
    n = 6
    offsets = (torch.rand(n ** 3, 3, generator=g) - 0.5) * 0.6
    occ = torch.rand(n ** 3, generator=g) < 0.5
    o = torch.rand(200, 3, generator=g) * n
    d = torch.nn.functional.normalize(torch.randn(200, 3, generator=g), dim=-1)
    tn, tf = torch.zeros(200), torch.full((200,), 3.0 * n)
    qt, cell, _, valid, _ = quads.trace(o, d, tn, tf, offsets, occ, n)
    ph, _ = quads.trace(o, d, tn, tf, offsets, occ, n, packed=True, cap_hint=2)  # retraced rows too
    lin = valid.reshape(-1).nonzero()[:, 0]
    assert torch.equal(ph.qt, qt.reshape(-1)[lin]) and torch.equal(ph.cell, cell.reshape(-1)[lin])
    assert torch.equal(ph.row * valid.shape[1] + ph.pos, lin) and torch.equal(ph.count, valid.sum(1))
    assert ph.width == valid.shape[1] and int(ph.count.sum()) > 0
