"""Texels per quad side from the photos: how finely the last stage and the asset sample a quad.

The binary model of the last stage reads its features at the nearest texel of a ``P x P`` patch
per quad, as the baked textures will (``quantize_final``). A fixed ``P`` undersamples a scene
whose quads cover many pixels: fern at 504 px, 64³ grid, quads about 8.4 px wide in the photos,
``P = 5`` (4 texel steps per quad side) lost 0.6 dB held out against the same model read
between texels (23.44 -> 22.82); read at ``P = 9`` it kept all but 0.14 of it. Quads of the fox
(5.7 px), the kitchen (5.0) and the castle (4.3) lost 0.2, 0.1 and 0.0 dB at 5.

So at the start of the last stage the patch is chosen from the pixel footprint: training rays
on a lattice find their first opaque quad (what the binary model shows them), its projected
side in that photo is measured, and the patch gives one texel step per pixel for the median ray,
``P = ceil(side) + 1``, at least the configured ``model.patch`` and at most ``max_patch``. The
asset grows with ``P²``, so ``P`` is also capped where the estimated asset (the distinct quads
the lattice found, times what a quad costs at ``P``) would pass ``asset_mb``.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import torch

from heritage_nerf.models.views import Camera
from heritage_nerf.models.visible import first_opaque, lattice_rays, projected_area, quad_world_corners

BYTES_PER_TEXEL = 3.7
"""Asset bytes per texel: the two RGBA feature PNGs as the bake writes them (3.4 to 3.7 on the
fox, fern, kitchen and castle assets of issue 28's rows)."""
BYTES_PER_QUAD = 33.0
"""Asset bytes per kept quad besides its texels: binary mesh, manifest, evidence map (32 to 35)."""
MAX_RAYS = 1 << 21
"""Lattice rays at most (the stride grows on large photos); the fox's 43 photos at stride 2: 1.4 M."""


@dataclass
class TexelChoice:
    """What :func:`choose_patch` decided and from what."""

    patch: int
    """Texels per quad side chosen."""
    side_px: float
    """Median projected side, in training pixels, of the first opaque quad of a lattice ray."""
    quads: int
    """Distinct first-opaque quads the lattice found (the bake's kept quads: 0.7 to 1.1 times it)."""
    asset_mb: float
    """Estimated asset size at ``patch``."""
    limit: str
    """What set it: ``footprint``, ``budget``, ``max_patch`` or ``model.patch`` (the floor)."""
    rays: int
    seconds: float

    def to_dict(self) -> dict:
        return asdict(self)


def estimate_mb(quads: int, patch: int) -> float:
    """Estimated asset megabytes of ``quads`` kept quads at ``patch`` texels per side."""
    return quads * (patch * patch * BYTES_PER_TEXEL + BYTES_PER_QUAD) / 1e6


def patch_for(side_px: float, quads: int, lo: int, hi: int, budget_mb: float) -> tuple[int, str]:
    """``(patch, limit)``: ``ceil(side_px) + 1`` texels (one texel step per pixel of a quad
    ``side_px`` wide), clamped to ``[lo, hi]`` and to the largest patch whose
    :func:`estimate_mb` for ``quads`` stays within ``budget_mb`` (never below ``lo``)."""
    want = math.ceil(side_px) + 1 if math.isfinite(side_px) and side_px > 0 else lo
    per_quad = budget_mb * 1e6 / quads if quads > 0 else math.inf
    fit = math.floor(math.sqrt(max(0.0, (per_quad - BYTES_PER_QUAD) / BYTES_PER_TEXEL))) if quads > 0 else hi
    p, limit = want, "footprint"
    if hi < p:
        p, limit = hi, "max_patch"
    if fit < p:
        p, limit = fit, "budget"
    if p <= lo:
        p, limit = lo, ("model.patch" if limit == "footprint" else limit)
    return int(p), limit


@torch.no_grad()
def choose_patch(model, cameras: list[Camera], lo: int, hi: int, budget_mb: float, stride: int = 2,
                 chunk: int = 1 << 16) -> TexelChoice:
    """Choose the texel patch of ``model`` (frozen opacity, binary grid set) for ``cameras``.

    Each camera's pixels on a ``stride`` lattice (coarser if the total passes
    :data:`MAX_RAYS`) are traced to their first opaque quad; the quads' projected sides give
    the median footprint and their distinct ids the size estimate (:func:`patch_for`).
    """
    t0 = time.monotonic()
    dev = model.table.device
    total = sum(c.width * c.height for c in cameras)
    stride = max(int(stride), math.ceil(math.sqrt(total / MAX_RAYS)))
    sides, ids, rays = [], [], 0
    for cam in cameras:
        o, d = lattice_rays(cam, 1, stride, dev)  # the bake's lattice rule, one ray per pixel
        n = o.shape[0]
        rays += n
        for a in range(0, n, chunk):
            first, _, _ = first_opaque(model, o[a:a + chunk], d[a:a + chunk])
            q = first[first >= 0]
            if q.numel():
                area = projected_area(quad_world_corners(model, q), cam)
                ok = torch.isfinite(area)
                sides.append(area[ok].sqrt())
                ids.append(q)
    side = float(torch.cat(sides).median()) if sides and sum(s.numel() for s in sides) else float("nan")
    nq = int(torch.cat(ids).unique().numel()) if ids else 0
    patch, limit = patch_for(side, nq, lo, hi, budget_mb)
    return TexelChoice(patch, side, nq, estimate_mb(nq, patch), limit, rays, time.monotonic() - t0)
