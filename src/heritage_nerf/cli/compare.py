"""``hnerf compare A.png B.png [--json]``: PSNR, SSIM and LPIPS-Alex of two images.

Images with an alpha channel are composited on white (as NeRF-synthetic evaluation does), then
both are compared as [H,W,3] floats in [0,1]. A is taken as the prediction, B as the reference;
all three metrics are symmetric, so the order only matters for the table's labels.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from PIL import Image, UnidentifiedImageError

from heritage_nerf.cli.main import UsageError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "compare",
        help="PSNR / SSIM / LPIPS between two images",
        description="Print PSNR (dB, higher is better), SSIM (higher is better) and LPIPS "
                    "(AlexNet v0.1, lower is better) of image A against image B.",
    )
    p.add_argument("a", type=Path, metavar="A", help="first image (e.g. a render)")
    p.add_argument("b", type=Path, metavar="B", help="second image (e.g. the ground truth)")
    p.add_argument("--json", action="store_true",
                   help='print one JSON object {"psnr": .., "ssim": .., "lpips": ..}')
    p.set_defaults(func=run)


def load_rgb(path: Path) -> torch.Tensor:
    """Image file -> [H,W,3] float32 in [0,1]; alpha is composited over white."""
    if not path.is_file():
        raise UsageError(f"no such image file: {path}")
    try:
        with Image.open(path) as im:
            im.load()
            # 16-bit greyscale ('I;16', 'I') would be clipped by a plain RGB conversion.
            if im.mode in ("I", "I;16", "I;16B", "I;16L"):
                arr = np.asarray(im, dtype=np.float32) / 65535.0
                rgba = np.stack([arr, arr, arr, np.ones_like(arr)], axis=-1)
            else:
                rgba = np.asarray(im.convert("RGBA"), dtype=np.float32) / 255.0
    except (UnidentifiedImageError, OSError, ValueError) as e:
        raise UsageError(f"cannot read image {path}: {e}") from None
    rgb, alpha = rgba[..., :3], rgba[..., 3:]
    return torch.from_numpy(rgb * alpha + (1.0 - alpha))


def run(args: argparse.Namespace) -> int:
    from heritage_nerf.eval.lpips_weights import WeightsMissingError
    from heritage_nerf.eval.metrics import image_metrics

    a, b = load_rgb(args.a), load_rgb(args.b)
    if a.shape != b.shape:
        raise UsageError(f"images differ in size: {args.a} is {a.shape[1]}x{a.shape[0]}, "
                         f"{args.b} is {b.shape[1]}x{b.shape[0]} (width x height)")
    try:
        m = image_metrics(a, b)
    except WeightsMissingError as e:
        raise UsageError(str(e)) from None
    except ValueError as e:  # e.g. smaller than the SSIM window or LPIPS's minimum size
        raise UsageError(str(e)) from None
    if args.json:
        # PSNR of identical images is inf, which JSON cannot hold; null says "unbounded".
        out = {k: (None if v == float("inf") else v) for k, v in m.items()}
        print(json.dumps(out))
    else:
        print(f"{'metric':<8}{'value':>10}  note")
        print(f"{'PSNR':<8}{m['psnr']:>10.4f}  dB, higher is better")
        print(f"{'SSIM':<8}{m['ssim']:>10.4f}  higher is better")
        print(f"{'LPIPS':<8}{m['lpips']:>10.4f}  AlexNet v0.1, lower is better")
    return 0
