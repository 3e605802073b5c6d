"""Image-quality metrics: PSNR, SSIM and LPIPS-Alex v0.1 (offline weights).

Importing is cheap: the LPIPS weights are read only when an LPIPS model is first built.

Note: the function ``ssim`` shares its name with the submodule that defines it. The import below
runs after that submodule loads, so the attribute ``heritage_nerf.eval.ssim`` is the *function*;
reach the module's helpers with ``from heritage_nerf.eval.ssim import ssim_map`` (which always
resolves the module), not with ``import heritage_nerf.eval.ssim as m``. The LPIPS function is
called ``lpips_distance`` so that ``heritage_nerf.eval.lpips`` stays the module.
"""

from __future__ import annotations

from heritage_nerf.eval.lpips import LPIPS, lpips_distance, shared_lpips
from heritage_nerf.eval.metrics import exposure_matched_psnr, image_metrics, mean_metrics, psnr
from heritage_nerf.eval.ssim import ssim

__all__ = [
    "LPIPS", "exposure_matched_psnr", "image_metrics", "lpips_distance", "mean_metrics", "psnr", "shared_lpips", "ssim",
]
