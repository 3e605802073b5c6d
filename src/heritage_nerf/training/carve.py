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
    if fine.sky is not None and coarse.sky is not None and fine.sky.nodes == coarse.sky.nodes:
        fine.sky.load_state_dict(coarse.sky.state_dict())  # the same cube: the grid ends at the same place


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


@torch.no_grad()
def near_cameras(space, centres: torch.Tensor, radius, chunk: int = 1 << 15) -> torch.Tensor:
    """``[G^3]`` bool: cells that come within ``radius`` (world; a float, or ``[C]`` one per
    camera) of a camera centre ``centres [C, 3]``.

    A cell's extent is the world box of its 8 corners (mapped by the scene space: contracted
    shell cells are large, and one that holds a camera is in reach of it wherever its corners
    lie). The photographer stood there: nothing opaque can be that close to a lens that saw
    the scene through it."""
    g = space.res
    m = g + 1
    dev = centres.device
    ax = torch.arange(m, device=dev, dtype=torch.float32)
    u = torch.stack(torch.meshgrid(ax, ax, ax, indexing="ij"), -1)  # [m, m, m, 3], x slowest
    x = space.to_world(u.reshape(-1, 3)).reshape(m, m, m, 3)
    x = torch.where(torch.isfinite(x), x, torch.zeros_like(x))
    lo = x[:-1, :-1, :-1].clone()
    hi = x[:-1, :-1, :-1].clone()
    for i in (0, 1):
        for j in (0, 1):
            for k in (0, 1):
                c = x[i:i + g, j:j + g, k:k + g]
                lo = torch.minimum(lo, c)
                hi = torch.maximum(hi, c)
    lo, hi = lo.reshape(-1, 3), hi.reshape(-1, 3)
    out = torch.zeros(g ** 3, dtype=torch.bool, device=dev)
    r = torch.as_tensor(radius, dtype=torch.float32, device=dev).reshape(-1)
    for s in range(0, g ** 3, chunk):
        a, b = lo[s:s + chunk, None], hi[s:s + chunk, None]  # [C', 1, 3]
        gap = torch.maximum(a - centres[None], centres[None] - b).clamp(min=0)  # [C', N, 3]
        out[s:s + chunk] = (gap.norm(dim=-1) < r[None]).any(1)
    return out


@torch.no_grad()
def free_before_object(space, c2w: torch.Tensor, intrinsics: torch.Tensor, width: int, height: int,
                       margin: float, stride: int = 4, samples: int = 96,
                       distortion: torch.Tensor | None = None) -> torch.Tensor:
    """``[G^3]`` bool: cells that a training ray crosses before it reaches the object region.

    Every ray of a training photo that reaches the object box (:meth:`SceneSpace.object_entry`)
    saw the object through the stretch in front of it, so that stretch is empty. Nothing
    opaque may stand there, or the mesh would show it from every other camera whose rays do
    not cross it the same way -- the shards in front of a contracted scene's object. Rays on a
    lattice of ``stride`` pixels, ``samples`` points each, up to ``margin`` (world) before the
    entry (surfaces that pass through the box's faces keep their cells there).
    """
    from heritage_nerf.functional.rays import camera_rays

    g = space.res
    dev = c2w.device
    out = torch.zeros(g ** 3, dtype=torch.bool, device=dev)
    ys, xs = torch.meshgrid(torch.arange(stride / 2, height, stride, device=dev),
                            torch.arange(stride / 2, width, stride, device=dev), indexing="ij")
    uv = torch.stack([xs.reshape(-1), ys.reshape(-1)], -1).float()
    n = uv.shape[0]
    frac = (torch.arange(samples, device=dev, dtype=torch.float32) + 0.5) / samples
    for i in range(c2w.shape[0]):
        dist = None if distortion is None else distortion[i:i + 1].expand(n, -1)
        o, d = camera_rays(c2w[i:i + 1].expand(n, 4, 4), intrinsics[i:i + 1].expand(n, -1), uv, dist)
        t = space.object_entry(o, d) - margin
        ok = torch.isfinite(t) & (t > 0)
        if not bool(ok.any()):
            continue
        o, d, t = o[ok], d[ok], t[ok]
        x = o[:, None] + (t[:, None] * frac[None])[..., None] * d[:, None]  # [n, samples, 3]
        u = space.to_grid(x.reshape(-1, 3)).floor().long()
        inside = ((u >= 0) & (u < g)).all(-1)
        u = u[inside]
        out[(u[:, 0] * g + u[:, 1]) * g + u[:, 2]] = True
    return out


class DecayingWeight(WeightMax):
    """Per-cell max of recent hit compositing weights: ``v <- max(decay v, new weights)``.

    Occupancy from rendering weight, as Instant-NGP's grid keeps a decaying max of density:
    where training rays keep finding weight the value stays up; fog that early training spread
    everywhere fades once surfaces take the weight.
    """

    def decay(self, factor: float) -> None:
        self.value.mul_(factor)
