"""NeRF Blender synthetic scenes (``transforms_{train,val,test}.json`` + RGBA PNG).

Layout::

    scene/transforms_train.json   {"camera_angle_x": 0.69, "frames": [{"file_path": "./train/r_0",
    scene/transforms_val.json                                        "transform_matrix": 4x4}, ...]}
    scene/transforms_test.json
    scene/train/r_0.png ...        RGBA, alpha = object mask

``file_path`` has no extension (``.png`` is tried, then other image suffixes); ``transform_matrix`` is
camera-to-world in OpenGL axes, used as is. Images are composited over white (``background = 1``),
``masks`` = alpha. Intrinsics: ``fx = fy = 0.5 W / tan(0.5 camera_angle_x)``, ``cx = W / 2``,
``cy = H / 2`` at full resolution ``W x H``, then divided by the downscale factor. Files next to the
images that no frame lists (the test split's ``r_*_depth_0001.png`` 8-bit renders) are ignored.
Scene box: ``[-1.2, 1.2]^3`` (kind ``"object"``) unless the json has ``"aabb"``.
"""

from __future__ import annotations

import math
from pathlib import Path

import torch

from heritage_nerf.data.images import crop_note, find_image, load_rgb_batch
from heritage_nerf.data.scene import Scene, SceneError
from heritage_nerf.data.transforms import check_kind, parse_box, parse_matrix, read_json

SPLITS = ("train", "val", "test")
DEFAULT_BOX = ((-1.2, -1.2, -1.2), (1.2, 1.2, 1.2))
WHITE = (1.0, 1.0, 1.0)


def load_blender(root: Path, split: str = "train", downscale: int = 1) -> Scene:
    """Load one split (``"train"``, ``"val"`` or ``"test"``) of a Blender scene directory."""
    root = Path(root)
    if split not in SPLITS:
        raise SceneError(f"Blender scene {root} has splits {', '.join(SPLITS)}; got split={split!r}")
    jpath = root / f"transforms_{split}.json"
    data = read_json(jpath)
    if "camera_angle_x" not in data:
        raise SceneError(f"{jpath}: missing 'camera_angle_x' (horizontal field of view in radians)")
    angle = float(data["camera_angle_x"])
    if not 0.0 < angle < math.pi:
        raise SceneError(f"{jpath}: camera_angle_x = {angle} is not in (0, pi)")
    frames = data["frames"]
    if not frames:
        raise SceneError(f"{jpath} lists no frames")

    paths, mats, names = [], [], []
    for i, fr in enumerate(frames):
        where = f"{jpath} frame {i}"
        if "file_path" not in fr:
            raise SceneError(f"{where}: missing 'file_path'")
        p = find_image(root / fr["file_path"])
        if p is None:
            raise SceneError(f"{where}: image {root / fr['file_path']}(.png) not found")
        paths.append(p)
        mats.append(parse_matrix(fr, where))
        names.append(p.stem)

    images, alphas, (h_full, w_full) = load_rgb_batch(paths, downscale, background=WHITE)
    focal = 0.5 * w_full / math.tan(0.5 * angle) / downscale
    k = torch.tensor([focal, focal, 0.5 * w_full / downscale, 0.5 * h_full / downscale])
    n = len(paths)
    box = parse_box(data["aabb"], str(jpath)) if "aabb" in data else torch.tensor(DEFAULT_BOX)
    return Scene(
        images=images,
        c2w=torch.stack(mats).float(),
        intrinsics=k.float().expand(n, 4).clone(),
        names=names,
        scene_box=box,
        background=torch.tensor(WHITE),
        masks=alphas,
        kind=check_kind(data.get("hnerf_kind", "object"), jpath),
        source=str(root),
        split=split,
        meta={
            "format": "blender",
            "downscale": downscale,
            "original_size": [h_full, w_full],
            "camera_angle_x": angle,
            **crop_note((h_full, w_full), downscale),
            "files": [str(p.relative_to(root)) for p in paths],
        },
    )
