"""bake/prune: connected pieces of kept quads and the two pruning rules, on hand-built quad sets
whose answer is known, and the union-find against scipy's connected components."""

from __future__ import annotations

import pytest
import torch

from heritage_nerf.bake.prune import components, components_reference, prune
from heritage_nerf.functional import quads

N = 6


def qid(axis: int, cell) -> int:
    """Quad id of axis ``axis`` with corner cell ``cell`` (functional/quads)."""
    return axis * N ** 3 + int(quads.flat_index(torch.tensor(cell), N))


def canonical(labels: torch.Tensor) -> list[int]:
    """Labels renamed to the smallest index of each class (compares partitions)."""
    first: dict[int, int] = {}
    return [first.setdefault(int(v), i) for i, v in enumerate(labels.tolist())]


# Axis-0 quads join the vertices of cells c, c+e_y, c+e_y+e_z, c+e_z.
A = [qid(0, (0, 0, 0)), qid(0, (0, 1, 0)),  # share the edge between cells (0,1,0) and (0,1,1)
     qid(0, (0, 2, 1))]                      # touches the second at the single vertex of cell (0,2,1)
B = [qid(1, (3, 3, 3))]                     # cells (3,3,3) (3,3,4) (4,3,4) (4,3,3): far from A
C = [qid(2, (0, 0, 4))]                     # cells (0,0,4) (1,0,4) (1,1,4) (0,1,4): z = 4, A reaches z = 2
D = [qid(0, (0, 3, 3))]                     # cells (0,3,3) (0,4,3) (0,4,4) (0,3,4): touches C? no, A? no


def test_edge_and_vertex_neighbours_connect_and_gaps_do_not():
    ids = torch.tensor(A + B + C + D)
    lab = components(quads.quad_corner_cells(ids, N))
    assert lab.tolist() == [0, 0, 0, 3, 4, 5]
    # two quads one cell apart share no corner: separate pieces
    gap = torch.tensor([qid(0, (0, 0, 0)), qid(0, (0, 2, 0))])
    assert components(quads.quad_corner_cells(gap, N)).tolist() == [0, 1]
    # quads of different axes around one grid vertex are one piece
    star = torch.tensor([qid(0, (2, 2, 2)), qid(1, (2, 2, 2)), qid(2, (2, 2, 2))])
    assert components(quads.quad_corner_cells(star, N)).tolist() == [0, 0, 0]


def test_prune_rules_and_counts_by_hand():
    ids = torch.tensor(A + B + C)
    seen = torch.tensor([True, False, False, True, False])  # A seen by one quad, B seen, C extra only
    p = prune(ids, seen, N, min_quads=3)
    assert p.keep.tolist() == [True, True, True, False, False]
    assert (p.components, p.unseen_quads, p.unseen_components, p.small_quads, p.small_components) == (1, 1, 1, 1, 1)
    # without the size rule, B stays; C (seen only from extra views) still goes
    p = prune(ids, seen, N, min_quads=0)
    assert p.keep.tolist() == [True, True, True, True, False] and p.small_quads == 0 and p.components == 2
    # an extra-only quad touching a seen piece extends it (the underside of an object)
    ext = torch.tensor(A + [qid(0, (0, 3, 2))])  # shares cell (0,3,2) with A's last quad
    p = prune(ext, torch.tensor([True, False, False, False]), N, min_quads=4)
    assert p.keep.all() and p.components == 1 and p.unseen_quads == 0
    # a piece of exactly min_quads stays, one less goes
    assert prune(torch.tensor(A), torch.ones(3, dtype=torch.bool), N, 3).keep.all()
    assert not prune(torch.tensor(A), torch.ones(3, dtype=torch.bool), N, 4).keep.any()
    empty = prune(torch.zeros(0, dtype=torch.long), torch.zeros(0, dtype=torch.bool), N)
    assert empty.keep.numel() == 0 and empty.components == 0


def test_union_find_matches_bfs_and_scipy():
    sp = pytest.importorskip("scipy.sparse")
    csgraph = pytest.importorskip("scipy.sparse.csgraph")
    n = 12
    g = torch.Generator().manual_seed(0)
    for density in (0.01, 0.05, 0.2):
        ids = (torch.rand(3 * n ** 3, generator=g) < density).nonzero()[:, 0]
        c = quads.quad_corner_cells_reference(ids, n)
        ok = (c >= 0).all(1) & (c < n ** 3).all(1)  # some ids are no quad of the grid: drop them
        axis, cell = ids // n ** 3, quads.unflatten_index(ids % n ** 3, n)
        u, v = cell.gather(1, ((axis + 1) % 3)[:, None])[:, 0], cell.gather(1, ((axis + 2) % 3)[:, None])[:, 0]
        ids = ids[ok & (u <= n - 2) & (v <= n - 2)]
        cc = quads.quad_corner_cells(ids, n)
        got = components(cc)
        assert canonical(got) == canonical(components_reference(cc))
        assert got.tolist() == canonical(got)  # the label is the smallest quad index of the piece
        # scipy on the quad-cell incidence graph
        Q = ids.shape[0]
        rows = torch.arange(Q).repeat_interleave(4).numpy()
        cols = (cc.reshape(-1) + Q).numpy()
        m = sp.coo_matrix((torch.ones(4 * Q).numpy(), (rows, cols)), shape=(Q + n ** 3, Q + n ** 3))
        _, lab = csgraph.connected_components(m, directed=False)
        assert canonical(got) == canonical(torch.as_tensor(lab[:Q]))


def test_long_chain_converges():
    # a piece 40 quads long (a worst case for label propagation without jumps)
    n = 44
    ids = torch.tensor([2 * n ** 3 + int(quads.flat_index(torch.tensor([i, 0, 0]), n)) for i in range(40)])
    ids = ids.flip(0)  # largest id first: the smallest label has to travel the whole chain
    lab = components(quads.quad_corner_cells(ids, n))
    assert lab.tolist() == [0] * 40
