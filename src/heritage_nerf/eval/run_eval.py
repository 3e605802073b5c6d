"""Evaluate a training run on a split: PSNR / SSIM / LPIPS of the continuous and binary models."""

from __future__ import annotations

import math

import torch

from heritage_nerf.data import load_scene
from heritage_nerf.eval.metrics import exposure_matched_psnr, image_metrics
from heritage_nerf.models.views import render_view, scene_camera
from heritage_nerf.training.run import load_model


def shipped_render_options(cfg) -> dict:
    """How the shipped (binary) model is rendered: the viewer's supersampling and, when the run
    trained for it, the baked texel resolution with 8-bit features."""
    return {"supersample": cfg.supersample, "quantize": cfg.quantize_final}


def evaluate_run(run_dir, data: str | None = None, split: str = "test", downscale: int | None = None,
                 device: str = "auto", with_lpips: bool = True, max_views: int | None = None,
                 progress=None) -> dict:
    """Metrics of a run's continuous and binary models on ``split`` of a scene.

    Args:
        run_dir: the run directory.
        data: scene directory (default: the one the run was trained on).
        split: which split to evaluate.
        downscale: load-time downscale (default: the run's).
        device: ``auto`` / ``cpu`` / ``cuda``.
        with_lpips: also compute LPIPS-Alex.
        max_views: evaluate only the first N views (quick checks).
        progress: optional callable ``progress(done, total)``.

    Returns: ``{"continuous": {psnr, ssim, lpips, psnr_matched, psnr_right}, "binary": {...}, "train_seconds", "steps",
    "views", "split", "data"}`` (``psnr_matched``: eval/metrics.exposure_matched_psnr); scenes with depth maps add ``depth_rmse`` (world units) per model.
    """
    model, info, meta, extra = load_model(run_dir, device)
    data = data or info.data
    ds = info.downscale if downscale is None else downscale
    scene = load_scene(data, split, ds)
    bg = scene.background if scene.background is not None else extra["background"]
    opts = shipped_render_options(info.config)
    n = scene.num_images if max_views is None else min(max_views, scene.num_images)
    sums = {"continuous": {}, "binary": {}}
    lp = None
    if with_lpips:
        from heritage_nerf.eval.lpips import shared_lpips

        lp = shared_lpips("cpu")
    for i in range(n):
        cam = scene_camera(scene, i)
        # the continuous model as it was trained (its transmittance cut-off, its clearest hits)
        out = render_view(model, cam, bg, binary=True, continuous=True, colour_eps=info.config.stop_transmittance,
                          min_alpha=info.config.min_hit_alpha, **opts)
        gt = scene.images[i]
        for name, key, dkey in (("continuous", "rgb", "depth"), ("binary", "rgb_binary", "depth_binary")):
            if with_lpips:
                mets = image_metrics(out[key].clamp(0, 1), gt, lp)
            else:
                from heritage_nerf.eval.metrics import psnr
                from heritage_nerf.eval.ssim import ssim

                mets = {"psnr": psnr(out[key].clamp(0, 1), gt), "ssim": ssim(out[key].clamp(0, 1), gt)}
            mets.update(exposure_matched_psnr(out[key].clamp(0, 1), gt))
            if scene.depths is not None:
                mets["depth_rmse"] = _depth_rmse(out[dkey], scene, i)
            for k, v in mets.items():
                sums[name].setdefault(k, []).append(v)
        if progress:
            progress(i + 1, n)
    result = {name: {k: float(sum(v) / len(v)) for k, v in d.items()} for name, d in sums.items()}
    result.update({"train_seconds": float(meta.get("elapsed", math.nan)), "steps": int(meta.get("step", 0)),
                   "views": n, "split": split, "data": str(data)})
    return result


def _depth_rmse(pred_dist: torch.Tensor, scene, i: int) -> float:
    """RMSE between rendered and sensor depth (z along the camera axis) where the sensor is valid."""
    from heritage_nerf.models.views import camera_ray_batch

    cam = scene_camera(scene, i)
    _, d = camera_ray_batch(cam, "cpu")
    forward = -cam.c2w[:3, 2].float()
    z_pred = pred_dist.reshape(-1) * (d @ forward)
    gt = scene.depths[i].reshape(-1)
    valid = gt > 0
    if not bool(valid.any()):
        return math.nan
    return float(torch.sqrt(((z_pred[valid] - gt[valid]) ** 2).mean()))
