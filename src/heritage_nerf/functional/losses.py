"""Training losses (reference §1). Each returns a scalar tensor."""

from __future__ import annotations

import torch


def rgb_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean squared error over ``[R, 3]`` colours."""
    return ((pred - target) ** 2).mean()


def offset_penalty(offsets: torch.Tensor, inside: float = 0.01, outside: float = 1000.0,
                   limit: float = 0.5) -> torch.Tensor:
    """Vertex-offset penalty: ``inside·|o|`` for components within the cell (``|o| <= limit``,
    grid units) and ``outside·|o|`` beyond it, averaged over ``offsets [V, 3]``. The huge outer
    weight pulls escaped vertices back; geometry additionally clamps them (functional/quads)."""
    a = offsets.abs()
    w = torch.where(a <= limit, torch.full_like(a, inside), torch.full_like(a, outside))
    return (w * a).mean() if a.numel() else offsets.sum() * 0


def sparsity_loss(alpha: torch.Tensor) -> torch.Tensor:
    """L1 on the opacities of the hits ``[M]``: discourages floaters in empty space."""
    return alpha.abs().mean() if alpha.numel() else alpha.sum() * 0


def depth_loss(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor,
               weight: torch.Tensor | None = None) -> torch.Tensor:
    """Squared error of expected ray distance ``pred [R]`` against ``target [R]`` where ``valid``,
    the weighted mean ``Σ w e² / Σ w`` with per-ray confidences ``weight [R]`` (None: all 1; SfM
    points carry one from their reprojection error)."""
    if weight is not None:
        valid = valid & (weight > 0)
    if not bool(valid.any()):
        return pred.sum() * 0
    err = (pred - target)[valid] ** 2
    if weight is None:
        return err.mean()
    w = weight[valid]
    return (w * err).sum() / w.sum()


def binarization_loss(alpha: torch.Tensor, transmittance: torch.Tensor, n_rays: int) -> torch.Tensor:
    """``Σ_i T_i α_i (1 - α_i)`` over the hits ``alpha [M]`` (with their transmittance
    ``transmittance [M]``, treated as a constant), averaged over ``n_rays`` rays.

    Zero when every opacity a ray can still see is 0 or 1, largest at 0.5: it pulls the
    continuous model towards the binary one, so that their two losses stop pulling apart.
    Hits hidden behind an opaque surface (``T ≈ 0``) are left alone."""
    if not alpha.numel():
        return alpha.sum() * 0
    return (transmittance.detach() * alpha * (1 - alpha)).sum() / max(1, n_rays)


def distortion_loss(weight: torch.Tensor, s: torch.Tensor, ray: torch.Tensor, n_rays: int) -> torch.Tensor:
    """mip-NeRF 360's distortion loss for point samples, on packed hits:
    ``Σ_r Σ_{i,j in r} w_i w_j |s_i - s_j| / n_rays``.

    Args:
        weight: ``[M]`` compositing weights of the hits (differentiable).
        s: ``[M]`` their distance along the ray in a normalised space (a constant here).
        ray: ``[M]`` ray index of each hit; hits of a ray are consecutive and sorted by ``s``.
        n_rays: rays in the batch.

    With the hits of a ray sorted, ``Σ_{i,j} w_i w_j |s_i - s_j| = 2 Σ_i w_i (s_i W_i - S_i)``
    where ``W_i, S_i`` are the sums of ``w_j`` and ``w_j s_j`` over the ray's hits before ``i``:
    linear time from exclusive prefix sums. Small when each ray's weight sits in one place (a
    surface), large for fog spread along it.
    """
    if not weight.numel():
        return weight.sum() * 0
    s = s.detach().to(torch.float64)
    w = weight.to(torch.float64)
    cw = torch.cumsum(w, 0) - w  # exclusive prefix sums over all hits
    cws = torch.cumsum(w * s, 0) - w * s
    first = torch.ones_like(ray, dtype=torch.bool)
    first[1:] = ray[1:] != ray[:-1]
    start = torch.cummax(torch.where(first, torch.arange(ray.shape[0], device=ray.device), 0), 0).values
    W = cw - cw.index_select(0, start)  # the same sums restarted at each ray's first hit
    S = cws - cws.index_select(0, start)
    return (2 * (w * (s * W - S)).sum() / max(1, n_rays)).to(weight.dtype)
