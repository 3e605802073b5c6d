"""Build the bundled demo scene ``samples/lego_100`` from the shared NeRF-synthetic lego.

Every train (100), val (10) and test (25) image is area-downscaled 8x (800 -> 100 px) with
premultiplied alpha (so that compositing the sample over white equals compositing the original over
white and then box-filtering, within 1/255), written as optimised RGBA PNG, next to
``transforms_{train,val,test}.json`` with the original ``camera_angle_x`` and matrices.

    .venv/bin/python scripts/make_sample.py [--src /work/shared/datasets/nerf_synthetic/lego]
                                             [--out samples/lego_100] [--factor 8]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
from pathlib import Path

import numpy as np
from PIL import Image

from heritage_nerf.data.images import composite_downscale, decode, find_image

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("HNERF_SHARED", REPO.parent / "shared"))
SPLITS = ("train", "val", "test")

SOURCE_MD = """# lego_100: the NeRF-synthetic lego scene at 100x100 px (bundled demo sample)

- Dataset: NeRF "Realistic Synthetic 360°" (Blender) scenes, Mildenhall et al., "NeRF: Representing
  Scenes as Neural Radiance Fields for View Synthesis", ECCV 2020. Scene: lego.
- Licence: the renders belong to the NeRF authors. The dataset's README credits the Blender model as
  "lego by Heinzelnisse (CC-BY-NC): https://www.blendswap.com/blend/11490", so this scene is
  **CC BY-NC** (attribution, non-commercial use only). Keep this file with the data.
- Copied from our shared copy `datasets/nerf_synthetic/lego/`, which was taken from GitHub
  `luo-ziyuan/CopyRNeRF-code`, path `data/nerf_synthetic/lego/`, commit
  `454f028b606be4eb69c629aa4019b501504fb12b`, checked against `shouxieai/nerf` commit
  `c56f8179fca38c84200e230e7cb1133f765ec998` (same git blobs: original renders). See that folder's
  SOURCE.md.

## How it was made
`scripts/make_sample.py` (factor {factor}):
- every image of train ({n_train}: all), val ({n_val}: r_0, r_10, ..., r_90) and test ({n_test}: r_0, r_8,
  ..., r_192) was area-downscaled {factor}x ({src_size} -> {dst_size} px): each output pixel is the
  mean over a {factor}x{factor} block with premultiplied alpha (alpha = mean alpha, colour =
  mean(colour * alpha) / mean alpha), rounded to 8 bits and written as optimised RGBA PNG;
- `transforms_{{train,val,test}}.json` keep `camera_angle_x` and every frame's `transform_matrix`
  (and `rotation`) unchanged; `file_path` points at the new files (`./train/r_0`, no extension);
- the test split's 8-bit `r_*_depth_0001.png` renders were not copied.

Loading this folder with downscale 1 equals loading the original with downscale 8 within 1/255
(checked by `tests/data/test_sample.py` when the shared datasets are present).
"""


def save_rgba(path: Path, rgb, alpha) -> None:
    arr = np.concatenate([rgb.numpy(), alpha.numpy()[..., None]], axis=2)
    arr = np.clip(np.rint(arr * 255.0), 0, 255).astype(np.uint8)
    Image.fromarray(arr, "RGBA").save(path, optimize=True)


def make_sample(src: Path, out: Path, factor: int = 8) -> dict:
    """Write the sample; returns ``{split: image count}``."""
    if out.exists():
        shutil.rmtree(out)
    counts, sizes = {}, None
    for split in SPLITS:
        meta = json.loads((src / f"transforms_{split}.json").read_text())
        (out / split).mkdir(parents=True)
        frames = []
        for fr in meta["frames"]:
            p = find_image(src / fr["file_path"])
            x = decode(p)
            rgb, alpha = composite_downscale(x, factor, background=None)
            sizes = (x.shape[1], rgb.shape[1])
            save_rgba(out / split / f"{p.stem}.png", rgb, alpha)
            frames.append({**fr, "file_path": f"./{split}/{p.stem}"})
        (out / f"transforms_{split}.json").write_text(json.dumps({**meta, "frames": frames}, indent=2) + "\n")
        counts[split] = len(frames)
    (out / "SOURCE.md").write_text(
        SOURCE_MD.format(factor=factor, n_train=counts["train"], n_val=counts["val"], n_test=counts["test"],
                         src_size=f"{sizes[0]}x{sizes[0]}", dst_size=f"{sizes[1]}x{sizes[1]}")
    )
    return counts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", type=Path, default=SHARED / "datasets" / "nerf_synthetic" / "lego")
    ap.add_argument("--out", type=Path, default=REPO / "samples" / "lego_100")
    ap.add_argument("--factor", type=int, default=8)
    args = ap.parse_args()
    counts = make_sample(args.src, args.out, args.factor)
    total = sum(f.stat().st_size for f in args.out.rglob("*") if f.is_file())
    print(f"wrote {args.out}: {counts}, {total / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
