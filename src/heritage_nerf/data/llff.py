"""LLFF forward-facing scenes (``poses_bounds.npy`` + ``images[_N]/``).

``poses_bounds.npy`` is ``[N, 17]`` float: per image a row-major ``3 x 5`` matrix ``[R | t | hwf]``
then ``near, far``. The columns of ``R`` are the camera's *down*, *right* and *back* axes in world
coordinates, ``t`` its centre, ``hwf = (H, W, focal)`` at full resolution. In OpenGL axes
(x right, y up, z back) the camera-to-world rotation is ``[right, -down, back] = [R1, -R0, R2]``;
``t`` is unchanged. Image ``i`` is the ``i``-th file (sorted by name) of the images folder.

Resolution: ``images_N`` holds the images downscaled ``N`` times (``images`` = full size). For
``downscale = d`` the folder ``images_d`` is used if present, else the largest available factor
``f < d`` dividing ``d``, area-downscaled by ``d / f`` at load time; if there is none, the smallest
larger factor is used with a warning (so the shared fern, which only has ``images_8``, loads with
any ``downscale <= 8``). Intrinsics: ``fx = fy = focal / d``, ``cx, cy`` = image centre.

Split (the ``llffhold = 8`` protocol): image ``i % 8 == 0`` is ``"test"`` (also ``"val"``), the rest
``"train"``, ``"all"`` is every image. Kind ``"forward"``, no background. Scene box: the bounding box
of every camera's view frustum between its own near and far bound (all images, not only the
split's, so every split gets the same box); world units are those of the poses (no rescaling —
``meta["near_far"]`` keeps the bounds).
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import torch

from heritage_nerf.data.images import IMAGE_SUFFIXES, crop_note, load_rgb_batch
from heritage_nerf.data.scene import Scene, SceneError

HOLDOUT = 8
SPLITS = ("train", "val", "test", "all")


def llff_to_opengl(poses: torch.Tensor) -> torch.Tensor:
    """``[N, 3, 4]`` LLFF ``[down, right, back | t]`` -> ``[N, 4, 4]`` OpenGL camera-to-world."""
    r = poses[:, :, :3]
    rot = torch.stack([r[:, :, 1], -r[:, :, 0], r[:, :, 2]], dim=-1)
    out = torch.zeros((poses.shape[0], 4, 4), dtype=poses.dtype)
    out[:, :3, :3] = rot
    out[:, :3, 3] = poses[:, :, 3]
    out[:, 3, 3] = 1.0
    return out


def frustum_box(c2w: torch.Tensor, intr: torch.Tensor, size: tuple[int, int], near_far: torch.Tensor) -> torch.Tensor:
    """Bounding box ``[2, 3]`` of the view frustums between ``near`` and ``far`` (depth along -z).

    ``c2w [N, 4, 4]`` OpenGL, ``intr [N, 4]`` ``(fx, fy, cx, cy)``, ``size = (H, W)``,
    ``near_far [N, 2]``. Corner rays go through the image corners ``(0|W, 0|H)``.
    """
    h, w = size
    fx, fy, cx, cy = intr.double().unbind(-1)
    us = torch.tensor([0.0, w, 0.0, w], dtype=torch.float64)
    vs = torch.tensor([0.0, 0.0, h, h], dtype=torch.float64)
    # camera-space directions with z = -1: x = (u - cx) / fx, y = -(v - cy) / fy
    dirs = torch.stack(
        [
            (us[None] - cx[:, None]) / fx[:, None],
            -(vs[None] - cy[:, None]) / fy[:, None],
            -torch.ones(len(fx), 4, dtype=torch.float64),
        ],
        dim=-1,
    )  # [N, 4, 3]
    pts = dirs[:, None] * near_far.double()[:, :, None, None]  # [N, 2, 4, 3]
    rot, t = c2w[:, :3, :3].double(), c2w[:, :3, 3].double()
    world = torch.einsum("nij,nkcj->nkci", rot, pts) + t[:, None, None]
    world = world.reshape(-1, 3)
    return torch.stack([world.min(0).values, world.max(0).values]).float()


def image_folders(root: Path) -> dict[int, Path]:
    """``{factor: folder}`` for ``images`` (1) and ``images_N`` folders holding image files."""
    out = {}
    for d in root.iterdir() if root.is_dir() else []:
        m = re.fullmatch(r"images(?:_(\d+))?", d.name)
        if m and d.is_dir() and any(p.suffix in IMAGE_SUFFIXES for p in d.iterdir()):
            out[int(m.group(1) or 1)] = d
    return out


def choose_factor(factors: list[int], downscale: int, where: str) -> tuple[int, int]:
    """``(folder factor f, extra area downscale e)`` for a requested ``downscale`` (``f * e`` = effective)."""
    if not factors:
        raise SceneError(f"{where}: no 'images' or 'images_N' folder with image files")
    if downscale in factors:
        return downscale, 1
    smaller = [f for f in factors if f < downscale and downscale % f == 0]
    if smaller:
        f = max(smaller)
        return f, downscale // f
    larger = sorted(f for f in factors if f > downscale)
    if not larger:
        raise SceneError(
            f"{where}: cannot make downscale {downscale} from image folders with factors {sorted(factors)}"
        )
    warnings.warn(
        f"{where}: no images at downscale {downscale} or a divisor of it; using images_{larger[0]} "
        f"(downscale {larger[0]})",
        stacklevel=3,
    )
    return larger[0], 1


def load_llff(root: Path, split: str = "train", downscale: int = 1) -> Scene:
    """Load one split of an LLFF scene directory."""
    root = Path(root)
    pb_path = root / "poses_bounds.npy"
    if split not in SPLITS:
        raise SceneError(f"{root}: split must be one of {', '.join(SPLITS)}, got {split!r}")
    try:
        pb = np.load(pb_path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise SceneError(f"cannot read {pb_path}: {e}") from e
    if pb.ndim != 2 or pb.shape[1] != 17 or not np.isfinite(pb).all():
        raise SceneError(f"{pb_path} must be a finite [N, 17] array, got shape {pb.shape}")
    n = pb.shape[0]
    poses = torch.from_numpy(pb[:, :15].reshape(n, 3, 5)).double()
    near_far = torch.from_numpy(pb[:, 15:17]).double()
    h_full, w_full, focal = (float(x) for x in poses[0, :, 4])

    folders = image_folders(root)
    f, extra = choose_factor(sorted(folders), downscale, str(root))
    folder = folders[f]
    files = sorted(p for p in folder.iterdir() if p.suffix in IMAGE_SUFFIXES)
    if len(files) != n:
        raise SceneError(f"{folder} has {len(files)} images but {pb_path} has {n} poses")
    eff = f * extra

    c2w = llff_to_opengl(poses[:, :, :4])
    # intrinsics of every image at the effective downscale (centre of the full frame)
    hwf = poses[:, :, 4]
    intr_all = torch.stack([hwf[:, 2], hwf[:, 2], 0.5 * hwf[:, 1], 0.5 * hwf[:, 0]], dim=-1) / eff
    box = frustum_box(c2w, intr_all, (h_full / eff, w_full / eff), near_far)

    if split == "all":
        idx = list(range(n))
    else:
        test = split in ("test", "val")
        idx = [i for i in range(n) if (i % HOLDOUT == 0) == test]
    if not idx:
        raise SceneError(f"{root}: split {split!r} has no images ({n} in all)")
    images, _, (h_img, w_img) = load_rgb_batch([files[i] for i in idx], extra)
    if abs(w_img * f / w_full - 1.0) > 0.02 or abs(h_img * f / h_full - 1.0) > 0.02:
        raise SceneError(
            f"{folder}: images are {w_img}x{h_img} but poses_bounds.npy says {w_full:g}x{h_full:g} / {f}"
        )
    # principal point at the centre of the actual image files (they may be rounded from W / f)
    intr = intr_all[idx].clone()
    intr[:, 2] = 0.5 * w_img / extra
    intr[:, 3] = 0.5 * h_img / extra
    t = torch.as_tensor(idx)
    return Scene(
        images=images,
        c2w=c2w[t].float(),
        intrinsics=intr.float(),
        names=[files[i].stem for i in idx],
        scene_box=box,
        background=None,
        kind="forward",
        source=str(root),
        split=split,
        meta={
            "format": "llff",
            "downscale": eff,
            "requested_downscale": downscale,
            "images_folder": folder.name,
            "original_size": [int(round(h_full)), int(round(w_full))],
            "near_far": near_far[t].tolist(),
            **crop_note((h_img, w_img), extra),
            "bounds": [float(near_far[:, 0].min()), float(near_far[:, 1].max())],
            "split_rule": f"index % {HOLDOUT} == 0 is test",
            "scene_box_rule": "bounding box of view frustums between near and far",
        },
    )
