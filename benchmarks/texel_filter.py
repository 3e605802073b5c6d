"""One baked asset read with both texel filters, on its held-out views: what bilinear texels give.

For every held-out view the asset's reference render with the manifest's filter and with
``nearest`` (what the MobileNeRF export's and glTF's viewers show), each scored against the
photo (PSNR), and with ``--figure OUT`` a JPEG of close-ups: per view in ``--views``, the
``--crop`` pixels square where the two readings differ most, photo | nearest | bilinear, each
enlarged ``--zoom`` times (pixel-replicated, so a texel block is seen as it is drawn).

    .venv/bin/python benchmarks/texel_filter.py runs/screen/bl/fox/asset \
        --views 0,3,4 --figure benchmarks/figures/fox_texel_filter.jpg
"""

from __future__ import annotations

import argparse
import math
import sys

import torch


def psnr(a: torch.Tensor, b: torch.Tensor) -> float:
    return -10.0 * math.log10(max(float(((a - b) ** 2).mean()), 1e-12))


def worst_crop(a: torch.Tensor, b: torch.Tensor, size: int) -> tuple[int, int]:
    """Top-left ``(y, x)`` of the ``size`` square where ``a, b [H, W, 3]`` differ most."""
    d = ((a - b) ** 2).mean(-1)[None, None]
    s = min(size, d.shape[-1], d.shape[-2])
    box = torch.nn.functional.avg_pool2d(d, s, stride=max(1, s // 4))[0, 0]
    k = int(box.argmax())
    return (k // box.shape[1]) * max(1, s // 4), (k % box.shape[1]) * max(1, s // 4)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("asset")
    ap.add_argument("--figure", help="write the close-ups here (JPEG)")
    ap.add_argument("--views", default="0,1", help="held-out views of the figure (default 0,1)")
    ap.add_argument("--crop", type=int, default=80, help="close-up side in pixels (default 80)")
    ap.add_argument("--zoom", type=int, default=3)
    args = ap.parse_args(argv)
    from heritage_nerf.data import load_scene
    from heritage_nerf.models.views import scene_camera
    from heritage_nerf.render import load_asset, render_asset
    from heritage_nerf.render.evaluate import asset_scene_args

    torch.set_num_threads(2)
    asset = load_asset(args.asset)
    data, down = asset_scene_args(asset)
    scene = load_scene(data, "test", down)
    bg = scene.background
    rows, scores = [], []
    show = {int(v) for v in args.views.split(",") if v != ""}
    print(f"{args.asset}: texel filter {asset.texel_filter}, patch {asset.patch}")
    for i in range(scene.num_images):
        cam = scene_camera(scene, i)
        own = render_asset(asset, cam, background=bg)["rgb"].clamp(0, 1)
        near = render_asset(asset, cam, background=bg, texel_filter="nearest")["rgb"].clamp(0, 1)
        gt = scene.images[i]
        scores.append((psnr(own, gt), psnr(near, gt)))
        print(f"held-out view {i}: {asset.texel_filter} {scores[-1][0]:.2f} dB, nearest {scores[-1][1]:.2f} dB")
        if i in show:
            y, x = worst_crop(own, near, args.crop)
            c = [t[y:y + args.crop, x:x + args.crop] for t in (gt, near, own)]
            rows.append(torch.cat(c, 1).repeat_interleave(args.zoom, 0).repeat_interleave(args.zoom, 1))
    n = len(scores)
    print(f"mean ({n} views): {asset.texel_filter} {sum(s[0] for s in scores) / n:.2f} dB, "
          f"nearest {sum(s[1] for s in scores) / n:.2f} dB")
    if args.figure and rows:
        import numpy as np
        from PIL import Image

        w = max(r.shape[1] for r in rows)
        img = torch.cat([torch.nn.functional.pad(r, (0, 0, 0, w - r.shape[1])) for r in rows], 0)
        Image.fromarray((img.numpy() * 255).astype(np.uint8)).save(args.figure, quality=90)
        print(f"figure: {args.figure} (photo | nearest | {asset.texel_filter}, x{args.zoom})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
