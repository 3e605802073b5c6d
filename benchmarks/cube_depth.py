"""Where a baked asset's surfaces sit against its object cube, seen from one camera.

    .venv/bin/python benchmarks/cube_depth.py ASSET [--view train:0] [--figure OUT.jpg]
    .venv/bin/python benchmarks/cube_depth.py ASSET --bands test

``--bands SPLIT``: over every view of the split, each band's share of the pixels, its PSNR and
its share of the squared error, and the share of pixels whose first surface is the sky (the
grid's end): where in depth a scene's error lives.

Renders the asset (reference renderer) from a view of its own scene and, per pixel, the first
surface's ``|p - centre|_inf / half`` (the object cube's own coordinates: < 1 inside the cube,
the contracted shell beyond). Prints the share of pixels per band and writes a figure: the photo |
the asset's render | that map (turbo: 0 blue, 1 green-yellow, 2 and beyond dark red).

Made for the fox (docs/real-captures.md, "The fox's snout and the object cube"): an object that
pokes out of its cube through the face the cameras look at cannot be modelled there, because
the cells in front of the cube are free space (``free_before_object``).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import torch

EDGES = [0, 0.9, 1.01, 1.5, 2, np.inf]
"""Bands of ``|p - centre|_inf / half`` (the object cube's own coordinates)."""


def first_surface_radius(asset, cam):
    """``(render dict, r [H*W])``: the reference render of ``asset`` from ``cam`` and each pixel's
    first surface in object-cube half-sizes (inf where nothing is hit)."""
    from heritage_nerf.models.views import camera_ray_batch
    from heritage_nerf.render import reference as ref

    cube = asset.manifest["cube"]
    centre, half = torch.tensor(cube["centre"]), float(cube["half"])
    out = ref.render_asset(asset, cam, supersample=1)
    o, d = camera_ray_batch(cam, "cpu")
    r = (o + d * out["depth"].reshape(-1, 1) - centre).abs().max(1).values / half
    r[out["acc"].reshape(-1) <= 0] = float("inf")
    return out, r


def bands(asset, scene) -> int:
    """Print each band's share of the pixels, PSNR and share of the squared error over every
    view of ``scene``, and the share that ends on the sky (the grid's outer cube)."""
    from heritage_nerf.models.views import scene_camera

    space = asset.manifest.get("space") or {}
    sky_r = float(space.get("far", np.inf)) * float(space.get("half", 1.0)) / float(asset.manifest["cube"]["half"])
    se, cnt, sky = np.zeros(len(EDGES) - 1), np.zeros(len(EDGES) - 1), 0
    for i in range(scene.num_images):
        out, r = first_surface_radius(asset, scene_camera(scene, i))
        err = ((out["rgb"].clamp(0, 1) - scene.images[i]) ** 2).mean(-1).reshape(-1).numpy()
        b = np.digitize(r.numpy(), EDGES[1:-1])
        se += np.bincount(b, weights=err, minlength=len(se))
        cnt += np.bincount(b, minlength=len(se))
        sky += int((r.numpy() >= 0.99 * sky_r).sum())
    whole = -10 * np.log10(se.sum() / cnt.sum())
    print(f"{scene.num_images} views of split {scene.split}; PSNR of all pixels {whole:.2f} dB; "
          f"first surface on the sky: {sky / cnt.sum():.3f} of the pixels")
    for k in range(len(se)):
        mse = se[k] / max(cnt[k], 1)
        print(f"  [{EDGES[k]:g}, {EDGES[k + 1]:g}) half-sizes: {cnt[k] / cnt.sum():.3f} of the pixels, "
              f"{-10 * np.log10(max(mse, 1e-12)):.2f} dB, {se[k] / se.sum():.3f} of the squared error")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("asset")
    ap.add_argument("--view", default="train:0", help="SPLIT:INDEX of the asset's scene (default train:0)")
    ap.add_argument("--figure", help="write photo | render | cube map here (JPEG or PNG)")
    ap.add_argument("--bands", metavar="SPLIT", help="instead: the error per band over every view of SPLIT")
    args = ap.parse_args()
    from heritage_nerf.data import load_scene
    from heritage_nerf.eval.metrics import psnr
    from heritage_nerf.models.views import scene_camera
    from heritage_nerf.render.asset import load_asset
    from heritage_nerf.render.evaluate import asset_scene_args

    asset = load_asset(args.asset)
    data, ds = asset_scene_args(asset)
    if args.bands:
        return bands(asset, load_scene(data, args.bands, ds))
    split, index = args.view.split(":")
    scene = load_scene(data, split, ds)
    cam = scene_camera(scene, int(index))
    cube = asset.manifest["cube"]
    centre, half = torch.tensor(cube["centre"]), float(cube["half"])
    out, r = first_surface_radius(asset, cam)
    r = r.reshape(cam.height, cam.width)
    rgb, gt = out["rgb"].clamp(0, 1), scene.images[int(index)]
    at = float((cam.c2w[:3, 3] - centre).abs().max()) / half
    print(f"{args.view}: asset {psnr(rgb, gt):.2f} dB; camera at {at:.2f} cube half-sizes")
    edges = [0, 0.5, 0.9, 0.99, 1.01, 1.1, 1.5, 2, np.inf]
    hist = np.histogram(r.numpy().ravel(), bins=edges)[0] / r.numel()
    print("pixels by first surface |p - c|_inf / half:",
          ", ".join(f"[{a:g}, {b:g}) {h:.3f}" for a, b, h in zip(edges[:-1], edges[1:], hist)))
    if args.figure:
        import matplotlib
        from PIL import Image

        m = (matplotlib.colormaps["turbo"](r.clamp(0, 2).numpy() / 2)[..., :3] * 255).astype(np.uint8)
        row = np.concatenate([(gt.numpy() * 255).astype(np.uint8), (rgb.numpy() * 255).astype(np.uint8), m], 1)
        Image.fromarray(row).save(args.figure, quality=88)
    return 0


if __name__ == "__main__":
    sys.exit(main())
