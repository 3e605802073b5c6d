"""Where a baked asset's surfaces sit against its object cube, seen from one camera.

    .venv/bin/python benchmarks/cube_depth.py ASSET [--view train:0] [--figure OUT.jpg]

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


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("asset")
    ap.add_argument("--view", default="train:0", help="SPLIT:INDEX of the asset's scene (default train:0)")
    ap.add_argument("--figure", help="write photo | render | cube map here (JPEG or PNG)")
    args = ap.parse_args()
    from heritage_nerf.data import load_scene
    from heritage_nerf.eval.metrics import psnr
    from heritage_nerf.models.views import camera_ray_batch, scene_camera
    from heritage_nerf.render import reference as ref
    from heritage_nerf.render.asset import load_asset
    from heritage_nerf.render.evaluate import asset_scene_args

    asset = load_asset(args.asset)
    data, ds = asset_scene_args(asset)
    split, index = args.view.split(":")
    scene = load_scene(data, split, ds)
    cam = scene_camera(scene, int(index))
    cube = asset.manifest["cube"]
    centre, half = torch.tensor(cube["centre"]), float(cube["half"])
    out = ref.render_asset(asset, cam, supersample=1)
    o, d = camera_ray_batch(cam, "cpu")
    depth = out["depth"].reshape(-1, 1)
    r = ((o + d * depth - centre).abs().max(1).values / half).reshape(cam.height, cam.width)
    r[out["acc"] <= 0] = float("inf")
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
