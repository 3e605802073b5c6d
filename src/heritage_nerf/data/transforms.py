"""instant-ngp / nerfstudio ``transforms.json`` scenes (real captures, our own capture output).

Accepted keys (top level, each of the camera keys may be overridden per frame as nerfstudio does):

- camera: ``fl_x``, ``fl_y`` (or ``camera_angle_x`` / ``camera_angle_y`` in radians), ``cx``, ``cy``
  (default ``w / 2``, ``h / 2``), ``w``, ``h`` (default: read from the image), ``k1 k2 p1 p2``
  (OpenCV distortion, default 0), ``camera_model`` (pinhole/OpenCV models only);
- ``frames[i].file_path`` relative to the json's folder (an extension-less path tries ``.png``,
  ``.jpg``, ...), ``frames[i].transform_matrix`` camera-to-world in OpenGL axes (used as is);
- optional ``frames[i].depth_file_path`` (uint16 PNG, ``value * depth_unit_scale_factor`` metres,
  default 1e-3 = millimetres; or ``.npy`` float metres), multiplied by the top-level ``depth_scale``
  (world units per metre) when present; ``frames[i].sparse_depth_path`` (``.npz`` of SfM points
  ``uv, depth, weight``, depth already in world units; see :mod:`heritage_nerf.data.sparse_depth`),
  which fills ``depths`` where a dense map has none and sets ``depth_weights``;
  ``frames[i].mask_path`` (1 = use, 0 = ignore);
- optional ``aabb`` ``[[minx, miny, minz], [maxx, maxy, maxz]]`` (the scene box), ``hnerf_kind``
  (``"object"`` default, ``"forward"``, ``"room"``), ``train_filenames`` / ``val_filenames`` /
  ``test_filenames`` (nerfstudio split lists).

Frames whose image is missing are skipped with one warning. Without split lists the present frames
are sorted by ``file_path``; sorted index ``i % 8 == 0`` is ``"test"`` (also ``"val"``), the rest is
``"train"``; ``"all"`` is every present frame. The scene box is computed from *all* present frames
so every split gets the same box (see :func:`estimate_box`).
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import torch

from heritage_nerf.data.images import (
    crop_note,
    find_image,
    has_alpha,
    image_size,
    load_map_batch,
    load_rgb_batch,
    read_depth,
    read_mask,
)
from heritage_nerf.data.scene import Scene, SceneError
from heritage_nerf.data.sparse_depth import sparse_depth_reader

KINDS = ("object", "unbounded", "forward", "room")
SPLITS = ("train", "val", "test", "all")
HOLDOUT = 8
PINHOLE_MODELS = ("PINHOLE", "SIMPLE_PINHOLE", "OPENCV", "SIMPLE_RADIAL", "RADIAL")
WHITE = (1.0, 1.0, 1.0)


def read_json(path: Path) -> dict:
    """Parse a JSON file or raise :class:`SceneError` naming it."""
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except FileNotFoundError as e:
        raise SceneError(f"file not found: {path}") from e
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SceneError(f"cannot parse {path}: {e}") from e
    if not isinstance(data, dict) or not isinstance(data.get("frames"), list):
        raise SceneError(f"{path} must be a JSON object with a 'frames' list")
    return data


def parse_matrix(frame: dict, where: str) -> torch.Tensor:
    """``frame["transform_matrix"]`` as float64 ``[4, 4]`` (a 3x4 matrix gets ``[0, 0, 0, 1]``)."""
    m = frame.get("transform_matrix")
    try:
        t = torch.tensor(m, dtype=torch.float64)
    except (TypeError, ValueError) as e:
        raise SceneError(f"{where}: transform_matrix is not a numeric matrix") from e
    if t.shape == (3, 4):
        t = torch.cat([t, torch.tensor([[0.0, 0.0, 0.0, 1.0]], dtype=torch.float64)])
    if t.shape != (4, 4) or not torch.isfinite(t).all():
        raise SceneError(f"{where}: transform_matrix must be a finite 4x4 matrix, got {list(t.shape)}")
    return t


def parse_box(aabb, where: str) -> torch.Tensor:
    """``[[minx, miny, minz], [maxx, maxy, maxz]]`` -> float32 ``[2, 3]``, checked."""
    try:
        box = torch.tensor(aabb, dtype=torch.float32)
    except (TypeError, ValueError) as e:
        raise SceneError(f"{where}: 'aabb' must be [[minx, miny, minz], [maxx, maxy, maxz]]") from e
    if box.shape != (2, 3) or not (box[1] > box[0]).all():
        raise SceneError(f"{where}: 'aabb' must be [[minx, miny, minz], [maxx, maxy, maxz]] with max > min")
    return box


def check_kind(kind, where) -> str:
    """Validate an ``hnerf_kind`` value."""
    if kind not in KINDS:
        raise SceneError(f"{where}: hnerf_kind must be one of {', '.join(KINDS)}, got {kind!r}")
    return str(kind)


def closest_point_to_axes(origins: torch.Tensor, dirs: torch.Tensor) -> tuple[torch.Tensor, float]:
    """Least-squares point closest to the lines ``o_i + t d_i``.

    Solves ``sum_i (I - d_i d_i^T) c = sum_i (I - d_i d_i^T) o_i`` (``d`` normalised). Returns
    ``(c [3], conditioning)`` where conditioning is the smallest eigenvalue of the system matrix
    divided by the number of lines (0: all axes parallel, 2/3: axes spread over all directions).
    """
    o = origins.double()
    d = torch.nn.functional.normalize(dirs.double(), dim=-1)
    proj = torch.eye(3, dtype=torch.float64) - d[:, :, None] * d[:, None, :]
    a = proj.sum(0)
    b = (proj @ o[:, :, None]).sum(0)[:, 0]
    cond = float(torch.linalg.eigvalsh(a)[0]) / len(o)
    if cond < 1e-9:
        return o.mean(0), cond
    return torch.linalg.solve(a, b), cond


OBJECT_GROWTH = 1.3
"""An object photographed in its surroundings: the pose-estimated cube is grown by this (see
:func:`estimate_box`)."""
CAMERA_KEEP_OUT = 0.88
"""... but its half-size stays below this share of the nearest camera's distance from the centre
(L-inf), so that every camera stays outside the cube (the space in front of it is free)."""


def estimate_box(c2w: torch.Tensor, half_fov: torch.Tensor, kind: str = "object",
                 surroundings: bool = False) -> tuple[torch.Tensor, str]:
    """Scene box ``[2, 3]`` from camera poses alone, and the rule used (for ``meta``).

    ``object`` (360 degree capture): centre ``c`` = least-squares point closest to all optical axes
    (:func:`closest_point_to_axes`); half-size ``s = median_i |o_i - c| * sin(median_i theta_i)``
    with ``theta_i`` the camera's narrower half field of view: the sphere of radius ``s`` around ``c``
    just fits in the view of a camera at the median distance, so the object a photographer framed
    fits inside the cube ``c +- s`` (which adds the cube's corners as margin).

    ``surroundings`` (photos of an object in its place, no alpha): the cube grows to
    ``max(s, min(OBJECT_GROWTH s, CAMERA_KEEP_OUT min_i |o_i - c|_inf))``. There the cells in front
    of the cube's faces are free space (training/carve.free_before_object), so a part of the object
    that pokes out of the cube towards the cameras cannot be modelled at all: ``c`` is where the
    axes meet, not the object's middle, and a statue's head or a mounted fox's snout reaches
    towards the photographer. On the instant-ngp fox the plain cube cut the head (its surfaces at
    0.93-1.01 half-sizes, the snout missing: docs/real-captures.md); grown 1.3x it scored 25.21 dB
    held out against 22.44 at equal steps. A box from SfM points (``aabb``) already holds the
    object and is not grown (the castle's, grown so, lost 2.7 dB).

    Used as well, with a warning to write ``aabb``, when the axes are nearly parallel (conditioning
    below 0.05) or ``c`` is behind most cameras — that is, a forward-facing or inside-out capture:
    then ``forward``: centre = camera centroid + mean view direction * ``r`` with
    ``r = max(4 * camera spread, 1)`` and half-size ``r``; ``room``: the cameras' bounding box padded on
    every side by ``max(its largest extent, 1)``.
    """
    o = c2w[:, :3, 3].double()
    fwd = -c2w[:, :3, 2].double()
    if kind == "object":
        c, cond = closest_point_to_axes(o, fwd)
        in_front = (((c - o) * fwd).sum(-1) > 0).double().mean()
        if cond >= 0.05 and in_front > 0.5:
            dist = (o - c).norm(dim=-1).median()
            s = float(dist * math.sin(float(half_fov.double().median())))
            if not surroundings:
                return torch.stack([c - s, c + s]).float(), "object: closest point to optical axes"
            nearest = float((o - c).abs().max(-1).values.min())
            grown = max(s, min(OBJECT_GROWTH * s, CAMERA_KEEP_OUT * nearest))
            return (torch.stack([c - grown, c + grown]).float(),
                    f"object in its surroundings: closest point to optical axes, grown x{grown / s:.2f}")
        kind = "forward"
        why = "camera axes do not converge on an object (forward-facing or inside-out capture?)"
    else:
        why = f"hnerf_kind is {kind!r}"
    warnings.warn(
        f"{why}: the scene box is a rough guess from camera positions; "
        "write 'aabb' (and 'hnerf_kind') into transforms.json",
        stacklevel=3,
    )
    if kind == "forward":
        centroid = o.mean(0)
        spread = float((o - centroid).norm(dim=-1).pow(2).mean().sqrt())
        r = max(4.0 * spread, 1.0)
        c = centroid + torch.nn.functional.normalize(fwd.mean(0), dim=0) * r
        return torch.stack([c - r, c + r]).float(), "forward: camera centroid + view direction"
    lo, hi = o.min(0).values, o.max(0).values
    pad = max(float((hi - lo).max()), 1.0)
    return torch.stack([lo - pad, hi + pad]).float(), "room: padded camera bounding box"


def frame_intrinsics(top: dict, frame: dict, size: tuple[int, int],
                     where: str) -> tuple[list[float], list[float], dict]:
    """Resolve ``(fx, fy, cx, cy)``, ``(k1, k2, p1, p2)`` for one frame at its image's full size.

    Per-frame keys override top-level ones. ``size`` is the image file's ``(H, W)``; when the json's
    ``w, h`` differ (images resized after calibration) the intrinsics are scaled to the file.
    """
    def get(key):
        for level in (frame, top):
            if key in level and level[key] is not None:
                return float(level[key])
        return None

    def focal(fl_key, angle_key, extent, level_order):
        for level in level_order:
            if level.get(fl_key) is not None:
                return float(level[fl_key])
            if level.get(angle_key) is not None:
                return 0.5 * extent / math.tan(0.5 * float(level[angle_key]))
        return None

    model = frame.get("camera_model", top.get("camera_model", "OPENCV"))
    if str(model).upper() not in PINHOLE_MODELS:
        raise SceneError(f"{where}: camera_model {model!r} is not supported (pinhole / OpenCV only)")
    h_img, w_img = size
    w, h = get("w") or float(w_img), get("h") or float(h_img)
    fx = focal("fl_x", "camera_angle_x", w, (frame, top))
    if fx is None:
        raise SceneError(f"{where}: no focal length (need 'fl_x' or 'camera_angle_x')")
    fy = focal("fl_y", "camera_angle_y", h, (frame, top)) or fx
    cx, cy = get("cx"), get("cy")
    cx = 0.5 * w if cx is None else cx
    cy = 0.5 * h if cy is None else cy
    notes = {}
    if (w, h) != (w_img, h_img):
        sx, sy = w_img / w, h_img / h
        if abs(sx - sy) > 0.01 * max(sx, sy):
            raise SceneError(f"{where}: image is {w_img}x{h_img} but the json says w, h = {w:g}, {h:g}")
        fx, cx, fy, cy = fx * sx, cx * sx, fy * sy, cy * sy
        notes["intrinsics_rescaled"] = [sx, sy]
    dist = [get(k) or 0.0 for k in ("k1", "k2", "p1", "p2")]
    if any(get(k) for k in ("k3", "k4")):
        notes["ignored_distortion"] = "k3/k4"
    return [fx, fy, cx, cy], dist, notes


def _split_names(data: dict, key: str) -> set[str] | None:
    names = data.get(key)
    return None if names is None else {str(Path(n).as_posix()).removeprefix("./") for n in names}


def load_transforms(path: Path, split: str = "train", downscale: int = 1) -> Scene:
    """Load one split of a ``transforms.json`` scene (``path`` = the file or its folder)."""
    path = Path(path)
    jpath = path / "transforms.json" if path.is_dir() else path
    root = jpath.parent
    if split not in SPLITS:
        raise SceneError(f"{jpath}: split must be one of {', '.join(SPLITS)}, got {split!r}")
    data = read_json(jpath)
    kind = check_kind(data.get("hnerf_kind", "object"), jpath)

    if not data["frames"]:
        raise SceneError(f"{jpath} lists no frames (expected 'frames': [{{'file_path', 'transform_matrix'}}, ...])")
    present, missing = [], []
    for i, fr in enumerate(data["frames"]):
        if "file_path" not in fr:
            raise SceneError(f"{jpath} frame {i}: missing 'file_path'")
        p = find_image(root / fr["file_path"])
        if p is None:
            missing.append(str(fr["file_path"]))
        else:
            present.append((str(Path(fr["file_path"]).as_posix()).removeprefix("./"), p, fr, i))
    if missing:
        warnings.warn(
            f"{jpath}: skipped {len(missing)} of {len(data['frames'])} frames whose image file is missing "
            f"(first: {', '.join(missing[:3])})",
            stacklevel=2,
        )
    if not present:
        raise SceneError(f"{jpath}: none of the {len(data['frames'])} listed image files exist")
    present.sort(key=lambda t: t[0])

    lists = {k: _split_names(data, f"{k}_filenames") for k in ("train", "val", "test")}
    if split == "all":
        pick = list(range(len(present)))
        rule = "all"
    elif lists[split] is not None or (split == "val" and lists["test"] is not None):
        wanted = lists[split] if lists[split] is not None else lists["test"]
        pick = [j for j, t in enumerate(present) if t[0] in wanted]
        rule = f"{split}_filenames"
    else:
        test = split in ("test", "val")
        pick = [j for j in range(len(present)) if (j % HOLDOUT == 0) == test]
        rule = f"sorted index % {HOLDOUT} == 0 is test"
    chosen = [present[j] for j in pick]
    if not chosen:
        raise SceneError(f"{jpath}: split {split!r} has no images ({len(present)} present in all, rule: {rule})")

    # Cameras of every present frame (for the split-independent scene box) and of the chosen ones.
    size = image_size(chosen[0][1])
    c2w_all = torch.stack([parse_matrix(fr, f"{jpath} frame {i}") for _, _, fr, i in present]).float()
    cams = [frame_intrinsics(data, fr, size, f"{jpath} frame {i}") for _, _, fr, i in present]
    k_all = torch.tensor([c[0] for c in cams], dtype=torch.float64)
    notes: dict = {}
    for c in cams:
        notes.update(c[2])
    if "aabb" in data:
        box, box_rule = parse_box(data["aabb"], str(jpath)), "aabb"
    else:
        half_fov = torch.minimum(torch.atan(0.5 * size[1] / k_all[:, 0]), torch.atan(0.5 * size[0] / k_all[:, 1]))
        surroundings = not any(has_alpha(p) for _, p, _, _ in present)  # no alpha: a real place around it
        box, box_rule = estimate_box(c2w_all, half_fov, kind, surroundings)

    paths = [t[1] for t in chosen]
    frames = [t[2] for t in chosen]
    alpha_bg = WHITE
    images, alphas, (h_full, w_full) = load_rgb_batch(paths, downscale, background=alpha_bg)
    n, h, w = images.shape[:3]
    k = k_all[pick].clone()
    k /= downscale
    dist = torch.tensor([cams[j][1] for j in pick], dtype=torch.float32)

    masks = alphas
    if any("mask_path" in fr for fr in frames):
        def mask_reader(j):
            fr, a = frames[j], None if alphas is None else alphas[j]
            if "mask_path" not in fr:
                return lambda: torch.ones(h, w) if a is None else a
            return lambda: read_mask(root / fr["mask_path"], downscale) * (1.0 if a is None else a)

        labels = [str(root / fr.get("mask_path", "(alpha)")) for fr in frames]
        masks = load_map_batch([mask_reader(j) for j in range(n)], (h, w), labels)

    scales = [cams[j][2].get("intrinsics_rescaled", (1.0, 1.0)) for j in pick]
    depths, depth_weights = _depth_maps(data, root, frames, scales, downscale, (h, w), notes)

    return Scene(
        images=images,
        c2w=c2w_all[pick],
        intrinsics=k.float(),
        names=[p.stem for p in paths],
        scene_box=box,
        background=None if alphas is None else torch.tensor(alpha_bg),
        distortion=dist if bool((dist != 0).any()) else None,
        masks=masks,
        depths=depths,
        depth_weights=depth_weights,
        kind=kind,
        source=str(root),
        split=split,
        meta={
            "format": "transforms",
            "downscale": downscale,
            "original_size": [h_full, w_full],
            "split_rule": rule,
            "scene_box_rule": box_rule,
            "skipped_missing": len(missing),
            **crop_note((h_full, w_full), downscale),
            "files": [t[0] for t in chosen],
            **notes,
        },
    )


def _depth_maps(data: dict, root: Path, frames: list[dict], uv_scales: list, downscale: int,
                shape: tuple[int, int], notes: dict) -> tuple[torch.Tensor | None, torch.Tensor | None]:
    """``(depths [N, h, w], depth_weights [N, h, w])`` of the chosen frames, or ``(None, None)``.

    Dense maps (``depth_file_path``) are sensor depth: weight 1 where valid. Sparse samples
    (``sparse_depth_path``, SfM track points) are rasterised at this downscale with their own
    weights and fill only the pixels a dense map leaves invalid. 0 = no depth (weight 0 there).
    """
    h, w = shape
    dense = any("depth_file_path" in fr for fr in frames)
    sparse = any("sparse_depth_path" in fr for fr in frames)
    if not (dense or sparse):
        return None, None
    depths = torch.zeros((len(frames), h, w))
    if dense:
        png_scale = float(data.get("depth_unit_scale_factor", 1e-3))
        world = float(data.get("depth_scale", 1.0))

        def depth_reader(fr):
            if "depth_file_path" not in fr:
                return lambda: torch.zeros(h, w)
            return lambda: read_depth(root / fr["depth_file_path"], downscale, png_scale, world)

        labels = [str(root / fr.get("depth_file_path", "(none)")) for fr in frames]
        depths = load_map_batch([depth_reader(fr) for fr in frames], (h, w), labels)
        notes["depth_unit_scale_factor"] = png_scale
        notes["depth_scale"] = world
    weights = (depths > 0).float()
    if sparse:
        def sparse_reader(j):
            fr = frames[j]
            if "sparse_depth_path" not in fr:
                return lambda: torch.zeros(2, h, w)
            return sparse_depth_reader(root / fr["sparse_depth_path"], downscale, (h, w), uv_scales[j])

        labels = [str(root / fr.get("sparse_depth_path", "(none)")) for fr in frames]
        maps = load_map_batch([sparse_reader(j) for j in range(len(frames))], (2, h, w), labels)
        fill = (depths <= 0) & (maps[:, 0] > 0)  # sensor depth wins where it has a value
        depths = torch.where(fill, maps[:, 0], depths)
        weights = torch.where(fill, maps[:, 1], weights)
        notes["sparse_depth_pixels"] = int(fill.sum())
    return depths, weights
