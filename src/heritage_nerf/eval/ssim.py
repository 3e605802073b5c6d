"""SSIM as the NeRF literature computes it (NeRF, mip-NeRF, 3DGS evaluation code).

For a Gaussian-weighted local window (size 11, sigma 1.5) around each pixel, per channel::

    l = (2 mu_x mu_y + C1) / (mu_x^2 + mu_y^2 + C1)
    cs = (2 s_xy + C2) / (s_x^2 + s_y^2 + C2)
    SSIM = mean over valid pixels and channels of l * cs

with C1 = (k1 L)^2, C2 = (k2 L)^2, k1 = 0.01, k2 = 0.03, data range L = 1. The filter is applied
separably with 'valid' convolution: only pixels whose whole window lies inside the image count,
so no border padding convention leaks into the number. The (co)variances are population
moments (no N/(N-1) factor). This equals scikit-image's ``structural_similarity`` with
``gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1`` (which filters
with reflected borders but then crops the same 5-pixel margin before averaging).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

WINDOW = 11
SIGMA = 1.5
K1 = 0.01
K2 = 0.03


def gaussian_kernel(size: int = WINDOW, sigma: float = SIGMA, dtype=torch.float64,
                    device=None) -> Tensor:
    """[size] normalised 1-D Gaussian taps centred on the middle tap."""
    x = torch.arange(size, dtype=dtype, device=device) - (size - 1) / 2
    g = torch.exp(-0.5 * (x / sigma) ** 2)
    return g / g.sum()


def _filter_valid(x: Tensor, g: Tensor) -> Tensor:
    """Separable 'valid' Gaussian blur of [B,1,H,W] -> [B,1,H-k+1,W-k+1]."""
    x = F.conv2d(x, g.view(1, 1, -1, 1))  # along H
    return F.conv2d(x, g.view(1, 1, 1, -1))  # along W


def ssim_map(pred: Tensor, gt: Tensor, data_range: float = 1.0, window: int = WINDOW,
             sigma: float = SIGMA, k1: float = K1, k2: float = K2) -> Tensor:
    """Per-pixel SSIM of [H,W,C] images -> [H-window+1, W-window+1, C].

    Computed in float64: the variances are differences of nearly equal second moments, and in
    float32 that cancellation alone costs ~1e-5 of SSIM on smooth images.
    """
    if pred.shape != gt.shape or pred.dim() != 3:
        raise ValueError(f"ssim expects two [H,W,C] images of equal shape, got "
                         f"{tuple(pred.shape)} and {tuple(gt.shape)}")
    h, w, c = pred.shape
    if min(h, w) < window:
        raise ValueError(f"ssim needs images of at least {window}x{window}, got {h}x{w}")
    x = pred.to(torch.float64).permute(2, 0, 1).unsqueeze(1)  # [C,1,H,W]: channels as batch
    y = gt.to(torch.float64).permute(2, 0, 1).unsqueeze(1)
    g = gaussian_kernel(window, sigma, dtype=torch.float64, device=x.device)

    # All five local moments in one batched pass.
    moments = _filter_valid(torch.cat([x, y, x * x, y * y, x * y]), g)
    mu_x, mu_y, xx, yy, xy = moments.split(c)
    # Clamp: rounding can make a variance of a flat patch slightly negative.
    var_x = (xx - mu_x**2).clamp_min(0.0)
    var_y = (yy - mu_y**2).clamp_min(0.0)
    cov = xy - mu_x * mu_y

    c1 = (k1 * data_range) ** 2
    c2 = (k2 * data_range) ** 2
    num = (2 * mu_x * mu_y + c1) * (2 * cov + c2)
    den = (mu_x**2 + mu_y**2 + c1) * (var_x + var_y + c2)
    return (num / den).squeeze(1).permute(1, 2, 0)  # [C,h,w] -> [h,w,C]


def ssim(pred: Tensor, gt: Tensor, data_range: float = 1.0) -> float:
    """Mean SSIM of two [H,W,C] images in [0, data_range] (per channel, then mean)."""
    return float(ssim_map(pred, gt, data_range=data_range).mean())
