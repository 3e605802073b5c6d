"""Coarse carving: find where surfaces can be before the full-resolution model starts.

At 128^3 with every cell occupied a ray crosses ~150 quads, so the first steps of the fine model
cost seconds each on a CPU and empty space is learned slowly. Instead, the same method is first
trained briefly at a coarse resolution (32^3: ~35 hits per ray, steps 10-20x cheaper); every
coarse cell that carried real compositing weight for some training ray in the second half of
that stage is kept, the mask is dilated by one coarse cell (a margin for thin parts and for the
fine vertices' offsets), and it is upsampled to the fine grid. The fine model then only searches
inside that shell, starting from the coarse model's features (:func:`warm_start`). Cells outside
it were either seen through (empty) or hidden behind surfaces from every training view --
skipping them cannot change what the training views see.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from heritage_nerf.models.feature_mesh import FeatureMesh


class WeightMax:
    """Running per-cell max of hit compositing weights ``[N^3]`` (flat cells ``value``)."""

    def __init__(self, res: int, device):
        self.res = res
        self.value = torch.zeros(res ** 3, device=device)

    def add(self, cells: torch.Tensor, weights: torch.Tensor) -> None:
        self.value.scatter_reduce_(0, cells, weights.float(), reduce="amax")


def carve_mask(weight_max: torch.Tensor, coarse_res: int, fine_res: int, threshold: float,
               dilate: int = 1) -> torch.Tensor:
    """Fine-grid mask ``[fine^3]`` bool from coarse per-cell max weights ``[coarse^3]``.

    Cells with max weight above ``threshold`` are kept, dilated by ``dilate`` coarse cells, and
    each coarse cell covers the fine cells whose centres fall inside it.
    """
    occ = (weight_max > threshold).float().reshape(1, 1, coarse_res, coarse_res, coarse_res)
    if dilate > 0:
        occ = F.max_pool3d(occ, kernel_size=2 * dilate + 1, stride=1, padding=dilate)
    centres = (torch.arange(fine_res, device=weight_max.device, dtype=torch.float32) + 0.5) * coarse_res / fine_res
    idx = centres.floor().long().clamp(0, coarse_res - 1)
    fine = occ[0, 0][idx][:, idx][:, :, idx]
    return fine.reshape(-1) > 0.5


def coarse_model_config(cfg, res: int, fine_levels=None):
    """The fine model's config at a coarse resolution; with the fine model's texture encoding
    ``fine_levels`` (functional/multires.Levels), the same encoding (warm_start copies it)."""
    from dataclasses import replace

    extra = {}
    if fine_levels is not None:
        extra = {"texture_base": fine_levels.res[0], "texture_finest": fine_levels.res[-1]}
    return replace(cfg.model, resolution=res, table_size=0, max_hits=0, **extra)


def make_coarse(fine: FeatureMesh, cfg, res: int) -> FeatureMesh:
    """A coarse model in the same scene space as ``fine``, ``res`` cells across its object box.

    Its whole grid is a uniform downscaling of the fine one (the shell keeps the same fraction),
    which :func:`carve_mask` and :func:`warm_start` rely on."""
    space = fine.space.with_resolution(res)
    m = FeatureMesh(coarse_model_config(cfg, res, fine.texture_levels), space=space)
    return m.to(fine.table.device)


@torch.no_grad()
def warm_start(fine: FeatureMesh, coarse: FeatureMesh, chunk: int = 1 << 18) -> None:
    """Start the fine model from the coarse one: fine corner features are the coarse feature
    field sampled at the fine corners (exact, since a trilinear field restricted to a sub-cell is
    trilinear), and the three MLPs are copied. Offsets start at zero."""
    nf, nc = fine.res, coarse.res
    m = nf + 1
    total = m ** 3
    dev = fine.table.device
    for s in range(0, total, chunk):
        idx = torch.arange(s, min(s + chunk, total), device=dev)
        v = torch.stack([idx % m, (idx // m) % m, idx // (m * m)], dim=-1)  # direct slot order
        x = v.float() * (nc / nf)
        cell = x.floor().long().clamp(0, nc - 1)
        feats = coarse.features(cell, (x - cell).clamp(0, 1))
        from heritage_nerf.functional.hashgrid import corner_slots

        fine.table.data[corner_slots(v, m, fine.table.shape[0])] = feats
    if fine.texture_levels is not None and coarse.texture_levels == fine.texture_levels:
        fine.fine.data.copy_(coarse.fine.data)
    fine.opacity_mlp.load_state_dict(coarse.opacity_mlp.state_dict())
    fine.texture_mlp.load_state_dict(coarse.texture_mlp.state_dict())
    fine.colour_mlp.load_state_dict(coarse.colour_mlp.state_dict())


@torch.no_grad()
def frustum_mask(space, c2w: torch.Tensor, intrinsics: torch.Tensor, width: int, height: int,
                 near: float, margin: float) -> torch.Tensor:
    """``[G^3]`` bool: cells some training camera can see (functional/frustum).

    A cell counts as seen when any of its 8 corners (mapped to the world by the scene space)
    lies in some camera's frustum, beyond ``near`` and within ``margin`` pixels of its image.
    Cells no camera sees can never be taught anything; searched, they only cost hits and
    become floaters from new viewpoints (Instant-NGP and nerfacc mark them dead the same way).
    """
    from heritage_nerf.functional.frustum import views_seeing

    g = space.res
    m = g + 1
    dev = c2w.device
    ax = torch.arange(m, device=dev, dtype=torch.float32)
    u = torch.stack(torch.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3)  # x slowest
    x = space.to_world(u)
    seen = views_seeing(x, c2w, intrinsics, width, height, near, margin) > 0
    seen &= torch.isfinite(x).all(-1)
    cells = F.max_pool3d(seen.float().reshape(1, 1, m, m, m), kernel_size=2, stride=1)
    return cells.reshape(-1) > 0.5


class DecayingWeight(WeightMax):
    """Per-cell max of recent hit compositing weights: ``v <- max(decay v, new weights)``.

    Occupancy from rendering weight, as Instant-NGP's grid keeps a decaying max of density:
    where training rays keep finding weight the value stays up; fog that early training spread
    everywhere fades once surfaces take the weight.
    """

    def decay(self, factor: float) -> None:
        self.value.mul_(factor)
