"""Pruning of the first-opaque quads: connected pieces that are too small or that no training
view sees.

Two kept quads are *connected* when they share a corner. Each grid cell owns one vertex and a
quad joins the vertices of its four corner cells (functional/quads), so quads sharing an edge
share two corner cells and quads touching at a vertex share one: both are "share a corner cell".
The pieces are the connected components of the kept quads under that relation.

Rules, applied in this order (a quad is counted under the first rule that removes it):

1. ``unseen``: a piece none of whose quads is the first opaque hit of a training-camera ray.
   The extra cameras around bounded objects are there to keep the back and the underside of
   the object a training view sees; a piece of its own that only they see is space that no
   training photo ever constrained (a floater under the table, junk inside the object).
2. ``small``: a piece of fewer than ``min_quads`` quads (nerf2mesh removes components under 16
   triangles, i.e. 8 of our quads). Such specks float in front of a view or in the contracted
   shell, where one barely trained cell bakes into a long far quad.

The components come from a union-find in plain torch (:func:`components`): min-label hooking of
roots across each quad-cell edge, then pointer jumping until every node points at its root.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from heritage_nerf.functional import quads

MIN_COMPONENT = 8
"""Default smallest piece kept, in quads (16 triangles, nerf2mesh's face threshold); measured in
benchmarks/results.md (Bake speed) on lego, the fox and sceaux."""


def components(corner_cells: torch.Tensor) -> torch.Tensor:
    """Connected components of quads given their corner cells.

    Args: ``corner_cells [Q, 4]`` int64 flat cells of each quad's corners (any ids: two quads
        are adjacent when they share one).
    Returns: ``[Q]`` int64 component label of each quad, the smallest quad index of its component.
    """
    Q = corner_cells.shape[0]
    dev = corner_cells.device
    if Q == 0:
        return torch.zeros(0, dtype=torch.long, device=dev)
    _, cell = torch.unique(corner_cells.reshape(-1), return_inverse=True)
    # bipartite graph: quads are nodes 0..Q-1, cells Q.. ; one edge per quad corner
    u = torch.arange(Q, device=dev).repeat_interleave(corner_cells.shape[1])
    v = cell + Q
    n = Q + int(cell.max()) + 1
    parent = torch.arange(n, device=dev)
    while True:
        pu, pv = parent.index_select(0, u), parent.index_select(0, v)
        lo = torch.minimum(pu, pv)
        # hook each root to the smallest root across its edges (roots only: every parent is a root
        # after the jumps below, and parent[x] <= x always holds, so no cycle can form)
        new = parent.clone()
        new.scatter_reduce_(0, pu, lo, reduce="amin")
        new.scatter_reduce_(0, pv, lo, reduce="amin")
        while True:
            jumped = new.index_select(0, new)
            if torch.equal(jumped, new):
                break
            new = jumped
        if torch.equal(new, parent):
            break
        parent = new
    # every quad's root is the smallest node of its component, and quads (0..Q-1) come before
    # cells, so the root is the component's smallest quad index
    return parent[:Q]


def components_reference(corner_cells: torch.Tensor) -> torch.Tensor:
    """Plain-Python breadth-first search, the reference of :func:`components` (small inputs)."""
    Q = corner_cells.shape[0]
    by_cell: dict[int, list[int]] = {}
    for q, row in enumerate(corner_cells.tolist()):
        for c in row:
            by_cell.setdefault(c, []).append(q)
    label = [-1] * Q
    for q0 in range(Q):
        if label[q0] >= 0:
            continue
        label[q0] = q0
        todo = [q0]
        while todo:
            q = todo.pop()
            for c in corner_cells[q].tolist():
                for r in by_cell[c]:
                    if label[r] < 0:
                        label[r] = q0
                        todo.append(r)
    return torch.tensor(label, dtype=torch.long)


@dataclass
class Pruned:
    """Result of :func:`prune`."""

    keep: torch.Tensor
    """``[Q]`` bool, the quads that stay."""
    components: int
    """Pieces kept."""
    unseen_quads: int
    unseen_components: int
    small_quads: int
    small_components: int


def prune(quad_ids: torch.Tensor, seen_by_training: torch.Tensor, res: int,
          min_quads: int = MIN_COMPONENT) -> Pruned:
    """Apply the rules of the module docstring to the first-opaque quads.

    Args: ``quad_ids [Q]`` int64 quad ids; ``seen_by_training [Q]`` bool, the quads that are the
        first opaque hit of some training-camera ray; ``res`` the grid size; ``min_quads`` the
        smallest piece kept (0 or 1: no size rule).
    """
    dev = quad_ids.device
    Q = quad_ids.shape[0]
    if Q == 0:
        z = torch.zeros(0, dtype=torch.bool, device=dev)
        return Pruned(z, 0, 0, 0, 0, 0)
    label = components(quads.quad_corner_cells(quad_ids, res))
    size = torch.bincount(label, minlength=Q)
    seen = torch.zeros(Q, dtype=torch.long, device=dev).index_add_(0, label, seen_by_training.to(dev).long()) > 0
    roots = size > 0  # [Q] one entry per component, at its label
    unseen_c = roots & ~seen
    small_c = roots & seen & (size < min_quads)
    keep = ~(unseen_c | small_c).index_select(0, label)
    return Pruned(keep, int((roots & ~unseen_c & ~small_c).sum()),
                  int(size[unseen_c].sum()), int(unseen_c.sum()), int(size[small_c].sum()), int(small_c.sum()))
