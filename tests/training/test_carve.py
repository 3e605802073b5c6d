"""training/carve: the coarse-to-fine carve mask and the warm start of the fine model."""

from __future__ import annotations

import itertools

import torch

from heritage_nerf.functional import quads
from heritage_nerf.models.feature_mesh import FeatureMesh, ModelConfig
from heritage_nerf.training.carve import WeightMax, carve_mask, make_coarse, warm_start
from heritage_nerf.training.config import TrainConfig


def cells_of(mask, n):
    return {tuple(c) for c in quads.unflatten_index(mask.nonzero()[:, 0], n).tolist()}


def box(xs, ys, zs):
    return set(itertools.product(xs, ys, zs))


def test_carve_mask_single_cell_upsampled():
    w = torch.zeros(4 ** 3)
    w[(1 * 4 + 2) * 4 + 3] = 0.3  # coarse cell (1, 2, 3)
    mask = carve_mask(w, 4, 8, threshold=0.1, dilate=0)
    assert mask.shape == (512,) and mask.dtype == torch.bool
    # fine cell i has its centre in coarse cell floor((i + .5) / 2): coarse 1 -> fine 2, 3
    assert cells_of(mask, 8) == box(range(2, 4), range(4, 6), range(6, 8))


def test_carve_mask_dilation():
    w = torch.zeros(4 ** 3)
    w[(1 * 4 + 2) * 4 + 3] = 0.3
    mask = carve_mask(w, 4, 8, threshold=0.1, dilate=1)
    # coarse x 0..2, y 1..3, z 2..3 (z = 4 is outside the grid) -> fine x 0..5, y 2..7, z 4..7
    assert cells_of(mask, 8) == box(range(0, 6), range(2, 8), range(4, 8))
    assert int(mask.sum()) == 6 * 6 * 4


def test_carve_mask_threshold_is_strict_and_non_integer_ratio():
    w = torch.zeros(3 ** 3)
    w[0] = 0.1  # equal to the threshold: dropped
    w[(2 * 3 + 0) * 3 + 1] = 0.5  # coarse (2, 0, 1)
    mask = carve_mask(w, 3, 8, threshold=0.1, dilate=0)
    # coarse index floor((i + .5) * 3 / 8): fine 0-2 -> 0, 3-4 -> 1, 5-7 -> 2
    assert cells_of(mask, 8) == box(range(5, 8), range(0, 3), range(3, 5))


def test_weight_max_keeps_the_running_max():
    wm = WeightMax(2, "cpu")
    wm.add(torch.tensor([0, 3, 3]), torch.tensor([0.2, 0.5, 0.1]))
    wm.add(torch.tensor([0, 7]), torch.tensor([0.1, 0.9]))
    assert torch.allclose(wm.value, torch.tensor([0.2, 0, 0, 0.5, 0, 0, 0, 0.9]))


def _models(fine_table_size=0):
    with torch.random.fork_rng():
        torch.manual_seed(0)
        cfg = TrainConfig(model=ModelConfig(resolution=8, feature_dim=5, hidden=8, table_size=fine_table_size))
        fine = FeatureMesh(cfg.model, centre=[0.5, -0.25, 1.0], half=1.5)
        coarse = make_coarse(fine, cfg, 4)
        coarse.table.data = torch.randn_like(coarse.table)
        coarse.offsets.data = torch.rand_like(coarse.offsets) * 0.4 - 0.2
        for mlp in (coarse.opacity_mlp, coarse.texture_mlp, coarse.colour_mlp):
            for p in mlp.parameters():
                p.data.add_(0.1)  # distinguish the MLPs from the fine model's
    return fine, coarse


def test_make_coarse_shares_the_cube():
    fine, coarse = _models(fine_table_size=2000)
    assert coarse.res == 4 and coarse.table.shape == (5 ** 3, 5)  # one slot per coarse corner
    assert torch.equal(coarse.centre, fine.centre) and float(coarse.half_size) == 1.5


def _field(m: FeatureMesh, x_world):
    xg, _ = m.to_grid(x_world, torch.zeros_like(x_world))
    cell = xg.floor().long().clamp(0, m.res - 1)
    return m.features(cell, (xg - cell).clamp(0, 1))


def test_warm_start_reproduces_the_coarse_field():
    for size in (0, 1000):  # direct indexing, exactly (N+1)^3 or more slots
        fine, coarse = _models(fine_table_size=size)
        before = _field(fine, torch.zeros(1, 3) + fine.centre)
        warm_start(fine, coarse)
        g = torch.Generator().manual_seed(1)
        lo = fine.centre - fine.half_size
        x = lo + torch.rand(300, 3, generator=g) * 2 * fine.half_size
        x[:2] = torch.stack([lo, lo + 2 * fine.half_size * 0.9999])  # the cube's corners
        with torch.no_grad():
            want, got = _field(coarse, x), _field(fine, x)
        assert float(want.abs().max()) > 0.5 and not torch.allclose(before, got[:1])
        assert torch.allclose(got, want, atol=1e-5)
        assert torch.equal(fine.offsets, torch.zeros_like(fine.offsets))
        for name in ("opacity_mlp", "texture_mlp", "colour_mlp"):
            a, b = getattr(fine, name).state_dict(), getattr(coarse, name).state_dict()
            assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), name


def test_carve_mask_dilation_at_the_grid_corner_and_same_resolution():
    w = torch.zeros(4 ** 3)
    w[0] = 1.0  # coarse (0, 0, 0)
    assert cells_of(carve_mask(w, 4, 4, 0.5, dilate=0), 4) == {(0, 0, 0)}
    assert cells_of(carve_mask(w, 4, 4, 0.5, dilate=1), 4) == box(range(2), range(2), range(2))
    assert cells_of(carve_mask(w, 4, 4, 0.5, dilate=2), 4) == box(range(3), range(3), range(3))
    assert cells_of(carve_mask(w, 4, 8, 0.5, dilate=1), 8) == box(range(4), range(4), range(4))
    assert not bool(carve_mask(torch.zeros(64), 4, 8, 0.5).any())


def test_carve_mask_two_cells_union():
    w = torch.zeros(4 ** 3)
    w[0] = 1.0  # (0, 0, 0)
    w[63] = 1.0  # (3, 3, 3)
    mask = carve_mask(w, 4, 8, 0.5, dilate=0)
    assert cells_of(mask, 8) == box(range(2), range(2), range(2)) | box(range(6, 8), range(6, 8), range(6, 8))
