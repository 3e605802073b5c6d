"""Metrics of a baked asset on a split: what the viewer would show, against the photos."""

from __future__ import annotations

from pathlib import Path


def asset_scene_args(asset, data=None, downscale: int | None = None) -> tuple[str, int]:
    """Scene directory and downscale to use with ``asset``: the given ones, else the baked run's
    (recorded in the manifest's ``source``)."""
    src = asset.manifest.get("source", {})
    data = data or src.get("data")
    if not data:
        from heritage_nerf.bake.manifest import AssetError

        raise AssetError(f"{asset.root}: the manifest names no scene; give --data SCENE_DIR")
    return str(data), int(downscale if downscale is not None else src.get("downscale", 1))


def asset_megabytes(root) -> float:
    """Size of every file of the asset directory, in MB (10^6 bytes)."""
    return sum(p.stat().st_size for p in Path(root).iterdir() if p.is_file()) / 1e6


def evaluate_asset(asset_dir, data=None, split: str = "test", downscale: int | None = None,
                   device: str = "auto", with_lpips: bool = True, max_views: int | None = None,
                   progress=None) -> dict:
    """PSNR / SSIM / LPIPS of the reference render of a baked asset on ``split`` of a scene.

    Args:
        asset_dir: the asset directory.
        data, downscale: scene and load-time downscale (default: the baked run's).
        split: which split's cameras and images.
        device: ``auto`` / ``cpu`` / ``cuda``.
        with_lpips: also compute LPIPS-Alex.
        max_views: only the first N views.
        progress: optional ``progress(done, total)``.
    Returns: ``{"baked": {psnr, ssim, lpips, psnr_matched, psnr_right}, "asset_mb", "views", "split", "data", "counts"}``.
    """
    from heritage_nerf.data import load_scene
    from heritage_nerf.eval.metrics import exposure_matched_psnr, image_metrics, psnr
    from heritage_nerf.eval.ssim import ssim
    from heritage_nerf.models.views import scene_camera
    from heritage_nerf.render.asset import load_asset
    from heritage_nerf.render.reference import render_asset
    from heritage_nerf.training.run import resolve_device

    asset = load_asset(asset_dir, resolve_device(device))
    data, ds = asset_scene_args(asset, data, downscale)
    scene = load_scene(data, split, ds)
    n = scene.num_images if max_views is None else min(max_views, scene.num_images)
    lp = None
    if with_lpips:
        from heritage_nerf.eval.lpips import shared_lpips

        lp = shared_lpips("cpu")
    sums: dict[str, list[float]] = {}
    for i in range(n):
        rgb = render_asset(asset, scene_camera(scene, i))["rgb"].clamp(0, 1)
        gt = scene.images[i]
        mets = image_metrics(rgb, gt, lp) if with_lpips else {"psnr": psnr(rgb, gt), "ssim": ssim(rgb, gt)}
        mets.update(exposure_matched_psnr(rgb, gt))
        for k, v in mets.items():
            sums.setdefault(k, []).append(float(v))
        if progress:
            progress(i + 1, n)
    return {"baked": {k: sum(v) / len(v) for k, v in sums.items()}, "asset_mb": asset_megabytes(asset_dir),
            "views": n, "split": split, "data": data, "counts": asset.manifest.get("counts", {})}
