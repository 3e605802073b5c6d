"""Image-quality metrics on [H,W,3] float images in [0,1]: PSNR, SSIM, LPIPS-Alex.

All three follow the conventions of the NeRF literature (see ``reference.md`` §4):
PSNR = 10·log10(1 / MSE) over all pixels and channels; SSIM with an 11-tap Gaussian window,
sigma 1.5 (:mod:`.ssim`); LPIPS v0.1 with the AlexNet backbone (:mod:`.lpips`).
Per-image values are averaged over a set of views (mean of PSNRs, not PSNR of the mean MSE),
which is how published tables are computed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor

from heritage_nerf.eval.ssim import ssim

METRIC_KEYS = ("psnr", "ssim", "lpips")


def _check_pair(pred: Tensor, gt: Tensor) -> None:
    if pred.shape != gt.shape or pred.dim() != 3 or pred.shape[-1] != 3:
        raise ValueError(f"expected two [H,W,3] images of equal shape, got "
                         f"{tuple(pred.shape)} and {tuple(gt.shape)}")


def psnr(pred: Tensor, gt: Tensor) -> float:
    """PSNR in dB of [H,W,3] images in [0,1]: 10·log10(1/MSE); ``inf`` for identical images."""
    _check_pair(pred, gt)
    # float64 so that a tiny MSE of a near-perfect render is not rounded to zero.
    mse = float(torch.mean((pred.to(torch.float64) - gt.to(torch.float64)) ** 2))
    return math.inf if mse == 0.0 else -10.0 * math.log10(mse)


def image_metrics(pred: Tensor, gt: Tensor, lpips=None) -> dict[str, float]:
    """``{"psnr", "ssim", "lpips"}`` of one [H,W,3] prediction against its [H,W,3] ground truth.

    ``lpips``: an :class:`~heritage_nerf.eval.lpips.LPIPS` module to use; when None a shared
    model for ``pred``'s device is built on first use (it needs the fetched weights).
    """
    from heritage_nerf.eval.lpips import shared_lpips  # lazy: loads weights only when needed

    _check_pair(pred, gt)
    model = shared_lpips(pred.device) if lpips is None else lpips
    return {
        "psnr": psnr(pred, gt),
        "ssim": ssim(pred, gt),
        "lpips": float(model.distance(pred, gt)[0]),
    }


def mean_metrics(preds: Sequence[Tensor], gts: Sequence[Tensor], lpips=None) -> dict[str, float]:
    """Mean of :func:`image_metrics` over pairs of [H,W,3] images (sizes may differ per pair)."""
    if len(preds) != len(gts):
        raise ValueError(f"{len(preds)} predictions but {len(gts)} ground-truth images")
    if not preds:
        raise ValueError("mean_metrics needs at least one image pair")
    sums = dict.fromkeys(METRIC_KEYS, 0.0)
    for pred, gt in zip(preds, gts):
        for k, v in image_metrics(pred, gt, lpips=lpips).items():
            sums[k] += v
    return {k: v / len(preds) for k, v in sums.items()}


def exposure_matched_psnr(pred: Tensor, gt: Tensor, ridge: float = 1e-4) -> dict[str, float]:
    """PSNR after matching each view's exposure, NeRF-W's protocol for photos whose camera
    exposed each shot on its own (7-Scenes' Kinect, phones): a ``3 x 4`` affine colour map
    ``gt ~ [pred, 1] A`` is fitted by least squares on the **left half** of the view and the PSNR
    is taken on the **right half** only, so no pixel that is scored was used to fit. A model can
    show one consistent appearance; this says how far it is from the photo apart from exposure.

    Args:
        pred, gt: ``[H, W, 3]`` images in [0, 1] (``W >= 2``).
        ridge: weight (per fitted pixel) pulling ``A`` towards the identity map, so that a flat
            left half (a wall, the sky) gives a map near identity instead of an arbitrary one.
    Returns: ``{"psnr_matched": PSNR of the mapped right half (clamped to [0, 1]),
    "psnr_right": PSNR of the unmapped right half}`` (the pair compares like with like).
    """
    _check_pair(pred, gt)
    w = pred.shape[1]
    if w < 2:
        raise ValueError(f"exposure matching needs images at least 2 pixels wide, got {w}")
    half = w // 2
    p = pred.to(torch.float64)
    g = gt.to(torch.float64)
    x = torch.cat([p[:, :half].reshape(-1, 3), torch.ones(p[:, :half].shape[0] * half, 1, dtype=p.dtype)], 1)
    y = g[:, :half].reshape(-1, 3)
    eye = torch.cat([torch.eye(3, dtype=p.dtype), torch.zeros(1, 3, dtype=p.dtype)], 0)  # [4, 3]
    lam = ridge * x.shape[0]
    a = torch.linalg.solve(x.T @ x + lam * torch.eye(4, dtype=p.dtype), x.T @ y + lam * eye)
    right = p[:, half:].reshape(-1, 3)
    mapped = (torch.cat([right, torch.ones(right.shape[0], 1, dtype=p.dtype)], 1) @ a).clamp(0, 1)
    shape = p[:, half:].shape
    return {"psnr_matched": psnr(mapped.reshape(shape), g[:, half:]), "psnr_right": psnr(p[:, half:], g[:, half:])}
