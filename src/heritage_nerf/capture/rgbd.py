"""RGB-D frames with known poses (ScanNet / 7-Scenes layouts of reference §3).

Two layouts are recognised:

- 7-Scenes / tsdf-fusion: ``frame-XXXXXX.color.(jpg|png)``, ``frame-XXXXXX.depth.png`` (uint16 mm),
  ``frame-XXXXXX.pose.txt`` (4x4 camera-to-world, OpenCV axes, metres) and ``camera-intrinsics.txt``
  (3x3 K of the depth camera) in one folder. 7-Scenes' colour and depth cameras are not
  registered: its published K (585 px) is the depth camera's, while the colour frames come from
  the Kinect's colour camera, about 525 px (COLMAP's self-calibration of the redkitchen colour
  frames: 523.6 / 522.4 px). Taking 585 for the colour frames too misplaces their rays by up to
  ~10 % of the way to the image edge (the kitchen trained to 17.3 dB held out instead of 18.7,
  docs/real-captures.md). So colour keeps its own K (``camera-intrinsics-color.txt`` when there
  is one, else 525 px when the file holds 7-Scenes' depth K, or ``CaptureOptions.color_focal``),
  and each depth map is reprojected into the colour camera (same centre: the two lenses' ~2.5 cm
  baseline is not known and is ignored).
- ScanNet export: ``color/N.jpg``, ``depth/N.png``, ``pose/N.txt`` and ``intrinsic/intrinsic_depth.txt``
  (4x4 or 3x3). ScanNet's colour (1296x968) is larger than its depth (640x480): colour is resized to
  the depth size and the depth intrinsics are used for both.

Depth 0 (and 65535, 7-Scenes' original marker) is invalid and written as 0. Frames whose pose is not
finite (ScanNet writes ``-inf`` for lost tracking) are skipped and listed; rotations are snapped to
the nearest orthonormal matrix.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from heritage_nerf.capture.options import CaptureError

POINT_STRIDE = 16  # back-project every 16th pixel of every frame for the scene's point cloud
SEVEN_SCENES_DEPTH_K = np.array([[585.0, 0, 320], [0, 585, 240], [0, 0, 1]])  # 7-Scenes' published K
SEVEN_SCENES_COLOR_K = np.array([[525.0, 0, 320], [0, 525, 240], [0, 0, 1]])  # its colour camera's


@dataclass
class RgbdFrame:
    """One RGB-D frame on disk: ``c2w`` is camera-to-world in OpenCV axes, metres."""

    name: str
    color: Path
    depth: Path
    c2w: np.ndarray
    k: np.ndarray  # [3, 3] intrinsics of the depth image (colour is brought to the same size)
    k_color: np.ndarray | None = None  # [3, 3] of the colour image at the depth size; None: ``k``


def read_matrix(path: Path) -> np.ndarray:
    """Whitespace-separated matrix from a text file."""
    try:
        return np.array([[float(v) for v in line.split()] for line in path.read_text().splitlines() if line.strip()])
    except ValueError as e:
        raise CaptureError(f"{path}: not a matrix of numbers ({e})") from e


def _natural(name: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


def find_frames(folder: Path) -> tuple[list[RgbdFrame], list[dict], str]:
    """Frames of ``folder`` in either layout; returns ``(frames, skipped, layout name)``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise CaptureError(f"{folder} is not a folder", ["Pass the folder that holds the RGB-D frames."])
    if (folder / "color").is_dir() and (folder / "depth").is_dir() and (folder / "pose").is_dir():
        return _scannet(folder) + ("scannet",)
    if list(folder.glob("frame-*.depth.png")):
        return _seven_scenes(folder) + ("7scenes",)
    raise CaptureError(
        f"{folder} is not an RGB-D capture",
        ["Expected 7-Scenes files (frame-000000.color.jpg, .depth.png, .pose.txt, camera-intrinsics.txt) "
         "or a ScanNet export (color/, depth/, pose/, intrinsic/)."],
    )


def _pose(path: Path) -> np.ndarray | None:
    m = read_matrix(path)
    if m.shape != (4, 4) or not np.isfinite(m).all():
        return None
    r = m[:3, :3]
    if abs(np.linalg.det(r) - 1.0) > 1e-2:
        return None
    u, _, vt = np.linalg.svd(r)  # 7-Scenes rotations are orthonormal to ~1e-4 only: snap to SO(3)
    m[:3, :3] = u @ vt
    return m


def _seven_scenes(folder: Path) -> tuple[list[RgbdFrame], list[dict]]:
    k_file = folder / "camera-intrinsics.txt"
    if not k_file.exists():
        raise CaptureError(
            f"{folder} has no camera-intrinsics.txt",
            ["Write the 3x3 K into camera-intrinsics.txt (7-Scenes: 585 0 320 / 0 585 240 / 0 0 1)."],
        )
    k = read_matrix(k_file)[:3, :3]
    k_color = None
    if (folder / "camera-intrinsics-color.txt").is_file():
        k_color = read_matrix(folder / "camera-intrinsics-color.txt")[:3, :3]
    elif np.allclose(k, SEVEN_SCENES_DEPTH_K):
        k_color = SEVEN_SCENES_COLOR_K.copy()
    frames, skipped = [], []
    for depth in sorted(folder.glob("frame-*.depth.png"), key=lambda p: _natural(p.name)):
        stem = depth.name[: -len(".depth.png")]
        color = next((folder / f"{stem}.color{ext}" for ext in (".jpg", ".png")
                      if (folder / f"{stem}.color{ext}").exists()), None)
        pose_file = folder / f"{stem}.pose.txt"
        if color is None or not pose_file.exists():
            skipped.append({"file": depth.name, "reason": "no matching .color image or .pose.txt"})
            continue
        pose = _pose(pose_file)
        if pose is None:
            skipped.append({"file": pose_file.name, "reason": "pose is not a finite rigid 4x4 matrix"})
            continue
        frames.append(RgbdFrame(stem, color, depth, pose, k, k_color))
    return frames, skipped


def _scannet(folder: Path) -> tuple[list[RgbdFrame], list[dict]]:
    intr = folder / "intrinsic"
    k_file = next((p for p in (intr / "intrinsic_depth.txt", intr / "intrinsic_color.txt") if p.exists()), None)
    if k_file is None:
        raise CaptureError(f"{folder}/intrinsic has no intrinsic_depth.txt",
                           ["Export the intrinsics with ScanNet's SensReader."])
    k = read_matrix(k_file)[:3, :3]
    frames, skipped = [], []
    for depth in sorted((folder / "depth").glob("*.png"), key=lambda p: _natural(p.name)):
        stem = depth.stem
        color = next((folder / "color" / f"{stem}{ext}" for ext in (".jpg", ".png")
                      if (folder / "color" / f"{stem}{ext}").exists()), None)
        pose_file = folder / "pose" / f"{stem}.txt"
        if color is None or not pose_file.exists():
            skipped.append({"file": f"depth/{depth.name}", "reason": "no matching color/ image or pose/ file"})
            continue
        pose = _pose(pose_file)
        if pose is None:
            skipped.append({"file": f"pose/{pose_file.name}", "reason": "pose is not a finite rigid 4x4 matrix"})
            continue
        frames.append(RgbdFrame(f"frame-{stem}", color, depth, pose, k))
    return frames, skipped


def with_color_focal(frames: list[RgbdFrame], focal: float | None) -> list[RgbdFrame]:
    """``frames`` with the colour camera's focal set (``CaptureOptions.color_focal``: None keeps
    the layout's rule, 0 the depth camera's K for colour)."""
    if focal is None:
        return frames
    out = []
    for f in frames:
        kc = None
        if focal > 0:
            kc = f.k.copy()
            kc[0, 0] = kc[1, 1] = float(focal)
        out.append(RgbdFrame(f.name, f.color, f.depth, f.c2w, f.k, kc))
    return out


def reproject_depth(depth_mm: np.ndarray, k_from: np.ndarray, k_to: np.ndarray) -> np.ndarray:
    """A depth map ``[H, W]`` (uint16 mm, 0 invalid) of a camera with ``k_from`` as seen by one
    with ``k_to`` at the same centre and orientation (nearest pixel, nearest depth wins)."""
    h, w = depth_mm.shape
    v, u = np.nonzero(depth_mm)
    z = depth_mm[v, u].astype(np.float64)
    x = (u + 0.5 - k_from[0, 2]) / k_from[0, 0]
    y = (v + 0.5 - k_from[1, 2]) / k_from[1, 1]
    u2 = np.floor(x * k_to[0, 0] + k_to[0, 2]).astype(np.int64)
    v2 = np.floor(y * k_to[1, 1] + k_to[1, 2]).astype(np.int64)
    ok = (u2 >= 0) & (u2 < w) & (v2 >= 0) & (v2 < h)
    flat, z = v2[ok] * w + u2[ok], z[ok]
    order = np.argsort(-z)  # far first: nearer depths written later win
    out = np.zeros(h * w, np.uint16)
    out[flat[order]] = z[order].astype(np.uint16)
    return out.reshape(h, w)


def load_frame(frame: RgbdFrame, max_size: int) -> tuple[Image.Image, np.ndarray, np.ndarray]:
    """``(colour RGB, depth uint16 mm with 0 = invalid, K [3, 3])`` at depth resolution, capped at
    ``max_size``; K is the colour camera's, and the depth is in its pixels."""
    with Image.open(frame.depth) as d:
        depth = np.array(d)
    if depth.ndim != 2 or depth.dtype not in (np.uint16, np.int32, np.uint8):
        raise CaptureError(f"{frame.depth}: expected a 16-bit single-channel depth PNG, "
                           f"got {depth.dtype} {depth.shape}")
    depth = depth.astype(np.int64)
    depth[(depth <= 0) | (depth >= 65535)] = 0
    depth = depth.astype(np.uint16)
    with Image.open(frame.color) as c:
        color = c.convert("RGB")
    h, w = depth.shape
    if color.size != (w, h):
        color = color.resize((w, h), Image.Resampling.LANCZOS)
    k = frame.k.copy()
    if frame.k_color is not None and not np.allclose(frame.k_color, frame.k):
        depth = reproject_depth(depth, frame.k, frame.k_color)
        k = frame.k_color.copy()
    s = min(1.0, max_size / max(w, h))
    if s < 1.0:
        size = (max(1, round(w * s)), max(1, round(h * s)))
        sx, sy = size[0] / w, size[1] / h
        color = color.resize(size, Image.Resampling.LANCZOS)
        depth = np.array(Image.fromarray(depth).resize(size, Image.Resampling.NEAREST))
        k[0, :] *= sx
        k[1, :] *= sy
    return color, depth, k


def backproject(depth_mm: np.ndarray, k: np.ndarray, c2w_cv: np.ndarray, color: np.ndarray | None = None,
                stride: int = POINT_STRIDE) -> tuple[np.ndarray, np.ndarray]:
    """World points (metres) of every ``stride``-th valid depth pixel, and their colours.

    Pixel centres ``(u + 0.5, v + 0.5)``; camera point ``z * K^-1 [u, v, 1]`` in OpenCV axes.
    """
    h, w = depth_mm.shape
    v, u = np.mgrid[stride // 2 : h : stride, stride // 2 : w : stride]
    z = depth_mm[v, u].astype(np.float64) / 1000.0
    ok = z > 0
    u, v, z = u[ok] + 0.5, v[ok] + 0.5, z[ok]
    x = (u - k[0, 2]) / k[0, 0] * z
    y = (v - k[1, 2]) / k[1, 1] * z
    cam = np.stack([x, y, z], 1)
    world = cam @ c2w_cv[:3, :3].T + c2w_cv[:3, 3]
    rgb = color[v.astype(int), u.astype(int)] if color is not None else np.full((len(world), 3), 128, np.uint8)
    return world, rgb
