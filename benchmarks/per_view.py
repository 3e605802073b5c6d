"""Per-view PSNR of a run's shipped (binary) model: held-out views beside training views.

A held-out mean says how far a model is from the photos, not why. Read per view, with the
training views beside it, it separates the two causes that need different work: a model that
does not fit its own photos (training views low too: capacity, steps, exposure, poses) and one
that fits them but not the views between or beyond (training views high, held-out low:
floaters, extrapolation, what no photo showed).

``--unseen-sky-tree VIEW`` adds the bound behind the sceaux castle's row: in held-out view
``VIEW`` the dark, non-blue pixels of the upper-left (a tree over the camera that no training
photo shows) are counted, and the view's PSNR is computed as if every other pixel were perfect
and those were drawn as the mean sky colour -- the best a model of the training photos can be
expected to do there. A heuristic mask, for this one capture (docs/real-captures.md).

``--figure OUT --views train:20,test:4``: those views as rows of photo | render | squared error
(scaled to its 99th percentile), a JPEG, to see where a view's error lives.

    .venv/bin/python benchmarks/per_view.py runs/accept2/sceaux/run [--every 4] [--unseen-sky-tree 0]
"""

from __future__ import annotations

import argparse
import math
import sys

import torch


def psnr_of(se: torch.Tensor) -> float:
    """PSNR of a mean squared error (images in [0, 1])."""
    return -10.0 * math.log10(max(float(se), 1e-12))


def sky_tree_bound(gt: torch.Tensor, pred: torch.Tensor) -> dict:
    """``gt, pred [H, W, 3]``: the unseen-tree bound described in the module docstring."""
    H, W, _ = gt.shape
    yy, xx = torch.meshgrid(torch.arange(H), torch.arange(W), indexing="ij")
    sky = (gt[..., 2] > gt[..., 0] + 0.08) & (gt.mean(-1) > 0.45) & (yy < H // 2)
    tree = (~sky) & (gt.mean(-1) < 0.45) & (xx < 0.45 * W) & (yy < 0.75 * H) & (gt[..., 1] >= gt[..., 2] - 0.05)
    se = ((pred - gt) ** 2).mean(-1)
    sky_colour = gt[sky].mean(0)
    se_tree = ((sky_colour - gt[tree]) ** 2).mean(-1)
    return {"tree_fraction": float(tree.float().mean()), "tree_mse_now": float(se[tree].mean()),
            "rest_psnr_now": psnr_of(se[~tree].mean()), "bound_psnr": psnr_of(se_tree.sum() / se.numel())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run")
    ap.add_argument("--every", type=int, default=4, help="training views: every N-th (default 4)")
    ap.add_argument("--unseen-sky-tree", type=int, metavar="VIEW", help="held-out view of the tree bound")
    ap.add_argument("--figure", help="write a JPEG of photo | render | error for --views here")
    ap.add_argument("--views", default="train:0,test:0", help="SPLIT:INDEX,... for --figure")
    args = ap.parse_args(argv)
    from heritage_nerf.data import load_scene
    from heritage_nerf.eval.run_eval import shipped_render_options
    from heritage_nerf.models.views import render_view, scene_camera
    from heritage_nerf.training.run import load_model

    model, info, _, extra = load_model(args.run, "cpu")
    opts = shipped_render_options(info.config)
    for split, step in (("test", 1), ("train", args.every)):
        scene = load_scene(info.data, split, info.downscale)
        bg = scene.background if scene.background is not None else extra["background"]
        ps = []
        for i in range(0, scene.num_images, step):
            out = render_view(model, scene_camera(scene, i), bg, binary=True, continuous=False, **opts)
            pred, gt = out["rgb_binary"].clamp(0, 1), scene.images[i]
            ps.append(psnr_of(((pred - gt) ** 2).mean()))
            if split == "test" and args.unseen_sky_tree == i:
                b = sky_tree_bound(gt, pred)
                print(f"held-out view {i}: unseen tree {b['tree_fraction']:.1%} of the pixels (MSE there "
                      f"{b['tree_mse_now']:.3f}); the rest now {b['rest_psnr_now']:.2f} dB; bound with "
                      f"everything else perfect: {b['bound_psnr']:.2f} dB")
        print(f"{split:5s} ({len(ps)} views): " + " ".join(f"{p:.1f}" for p in ps) + f"  mean {sum(ps) / len(ps):.2f}")
    if args.figure:
        figure(model, info, extra, opts, args.views, args.figure)
    return 0


def figure(model, info, extra, opts, views: str, out: str) -> None:
    """Rows of photo | render | squared error (see the module docstring) for ``views``."""
    import numpy as np
    from PIL import Image

    from heritage_nerf.data import load_scene
    from heritage_nerf.models.views import render_view, scene_camera

    rows, scenes = [], {}
    for item in views.split(","):
        split, i = item.split(":")
        scene = scenes.setdefault(split, load_scene(info.data, split, info.downscale))
        bg = scene.background if scene.background is not None else extra["background"]
        pred = render_view(model, scene_camera(scene, int(i)), bg, binary=True, continuous=False,
                           **opts)["rgb_binary"].clamp(0, 1)
        gt = scene.images[int(i)]
        err = ((pred - gt) ** 2).mean(-1)
        err = (err / err.quantile(0.99).clamp_min(1e-6)).clamp(0, 1)[..., None].expand_as(gt)
        rows.append(torch.cat([gt, pred, err], 1))
        print(f"figure: {split} view {i}: {psnr_of(((pred - gt) ** 2).mean()):.2f} dB")
    w = max(r.shape[1] for r in rows)
    img = torch.cat([torch.nn.functional.pad(r, (0, 0, 0, w - r.shape[1])) for r in rows], 0)
    Image.fromarray((img.numpy() * 255).astype(np.uint8)).save(out, quality=85)


if __name__ == "__main__":
    sys.exit(main())
