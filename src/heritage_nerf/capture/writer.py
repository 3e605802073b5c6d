"""The one place that writes a scene directory, atomically.

Everything goes into a hidden temporary directory next to the target (``.NAME.tmp-XXXX``); only
:meth:`SceneStaging.commit` renames it to the target. Any exception inside ``with SceneStaging(...)``
removes the temporary directory, so a failed capture leaves nothing behind.

Scene layout (the contract read by ``heritage_nerf.data.transforms``)::

    SCENE_DIR/
      transforms.json        intrinsics, per-frame c2w (OpenGL axes, normalised world), aabb, ...
      images/*.png           the images, upright and downscaled
      depth/*.png            RGB-D only: uint16 millimetres, 0 = invalid
      sparse_depth/*.npz     SfM only: per image, its track points as depth samples (see
                             capture/sparse_depth.py): uv, depth, weight, error, track_length, point_index
      sparse_points.ply      binary PLY, x y z float32 (normalised world) + red green blue uchar
      sparse_points.npy      [P, 6] float32: x, y, z (normalised world), r, g, b in [0, 1]
      colmap/sparse/0/       SfM only: the kept COLMAP model (source world, not normalised)
      capture_report.json    the health report
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from heritage_nerf.capture.options import CaptureError
from heritage_nerf.files import write_atomic

INTRINSIC_KEYS = ("fl_x", "fl_y", "cx", "cy", "w", "h", "k1", "k2", "p1", "p2")


class SceneStaging:
    """A scene being written: ``with SceneStaging(out) as stage: ...; stage.commit(...)``."""

    def __init__(self, out: str | Path, overwrite: bool = False):
        self.out = Path(out).absolute()
        if self.out.exists() and not self.out.is_dir():
            raise CaptureError(f"{self.out} exists and is not a directory")
        if self.out.is_dir() and any(self.out.iterdir()) and not overwrite:
            raise CaptureError(f"{self.out} already exists and is not empty", ["Pass --overwrite to replace it."])
        self.overwrite = overwrite
        self.tmp: Path | None = None
        self.committed = False

    def __enter__(self) -> "SceneStaging":
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.tmp-", dir=self.out.parent))
        (self.tmp / "images").mkdir()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if self.tmp is not None and self.tmp.exists():
            shutil.rmtree(self.tmp, ignore_errors=True)
        return False

    @property
    def images_dir(self) -> Path:
        return self.tmp / "images"

    @property
    def colmap_dir(self) -> Path:
        return self.tmp / "colmap"

    def write_image(self, name: str, image: Image.Image) -> str:
        """Save ``images/name`` (PNG); returns the path relative to the scene directory."""
        image.save(self.images_dir / name, compress_level=3)
        return f"images/{name}"

    def write_depth(self, name: str, depth_mm: np.ndarray) -> str:
        """Save ``depth/name`` as a uint16 PNG of millimetres (0 = invalid)."""
        d = np.asarray(depth_mm)
        if d.dtype != np.uint16:
            raise ValueError(f"depth must be uint16 millimetres, got {d.dtype}")
        (self.tmp / "depth").mkdir(exist_ok=True)
        Image.fromarray(d).save(self.tmp / "depth" / name)
        return f"depth/{name}"

    def write_sparse_depth(self, name: str, samples: dict[str, np.ndarray]) -> str:
        """Save ``sparse_depth/<stem of name>.npz`` (compressed; the arrays of
        :func:`sparse_depth.frame_sparse_depth`); returns the path relative to the scene directory."""
        rel = f"sparse_depth/{Path(name).stem}.npz"
        write_atomic(self.tmp / rel, write=lambda f: np.savez_compressed(f, **samples))
        return rel

    def remove_image(self, name: str) -> None:
        (self.images_dir / name).unlink(missing_ok=True)

    def commit(self, transforms: dict, points: np.ndarray, colors: np.ndarray, report) -> Path:
        """Write transforms.json, the points and the report, then move the scene into place."""
        pts = np.asarray(points, np.float32).reshape(-1, 3)
        rgb = np.asarray(colors, np.uint8).reshape(-1, 3)
        write_ply(self.tmp / "sparse_points.ply", pts, rgb)
        np.save(self.tmp / "sparse_points.npy", np.concatenate([pts, rgb.astype(np.float32) / 255.0], 1))
        transforms = dict(transforms, ply_file_path="sparse_points.ply")
        (self.tmp / "transforms.json").write_text(json.dumps(transforms, indent=2))
        (self.tmp / "capture_report.json").write_text(json.dumps(report.to_json(), indent=2))
        old = None
        if self.out.exists():  # empty, or overwrite was asked for
            old = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.old-", dir=self.out.parent))
            self.out.rename(old / "scene")
        self.tmp.rename(self.out)
        self.tmp = None
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        self.committed = True
        return self.out


def write_ply(path: Path, points: np.ndarray, colors: np.ndarray) -> None:
    """Binary little-endian PLY with ``x y z`` float32 and ``red green blue`` uchar per vertex."""
    n = len(points)
    rec = np.empty(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
    rec["x"], rec["y"], rec["z"] = points[:, 0], points[:, 1], points[:, 2]
    rec["r"], rec["g"], rec["b"] = colors[:, 0], colors[:, 1], colors[:, 2]
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {n}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(rec.tobytes())


def read_ply(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`write_ply`: ``(points [P, 3] float32, colors [P, 3] uint8)``."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    n = int(next(line.split()[-1] for line in data[:end].decode().splitlines() if line.startswith("element vertex")))
    rec = np.frombuffer(data[end:], count=n,
                        dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
    return np.stack([rec["x"], rec["y"], rec["z"]], 1), np.stack([rec["r"], rec["g"], rec["b"]], 1)


def holdout_split(file_paths: list[str], every: int, train_on_all: bool = False) -> tuple[list[str], list[str]]:
    """``(train, test)`` file paths: sorted by path, index ``i % every == 0`` is held out (the rule
    the scene loader applies to scenes without lists, written out so it is explicit); ``every``
    0 holds none out; ``train_on_all`` keeps the held-out paths in ``train`` too."""
    names = sorted(file_paths)
    test = [n for i, n in enumerate(names) if every and i % every == 0]
    train = names if train_on_all else [n for n in names if n not in set(test)]
    return train, test


def make_transforms(frames: list[dict], cameras: list[dict], kind: str, aabb: np.ndarray, normalization: dict,
                    source: str, depth_scale: float | None = None, split: tuple[list[str], list[str]] | None = None
                    ) -> dict:
    """The ``transforms.json`` dict.

    ``frames``: ``[{"file_path", "transform_matrix" (4x4 nested list), optional "depth_file_path",
    optional "sparse_depth_path"}]``.
    ``cameras``: intrinsics dict of each frame (same order; see ``geometry.camera_intrinsics``). The
    first frame's camera is written at the top level; when frames differ, each frame also carries
    its own ``fl_x, fl_y, cx, cy, w, h, k1, k2, p1, p2`` (nerfstudio's per-frame intrinsics).
    ``split``: ``(train, test)`` file paths (:func:`holdout_split`), written as nerfstudio's
    ``train_filenames`` / ``test_filenames``; None writes no lists (the loader's 1-in-8 rule).
    """
    first = cameras[0]
    out = {"camera_model": first["camera_model"]}
    out.update({k: _num(first[k]) for k in INTRINSIC_KEYS})
    per_frame = any(any(c[k] != first[k] for k in INTRINSIC_KEYS) for c in cameras)
    out_frames = []
    for f, cam in zip(frames, cameras):
        f = dict(f)
        if per_frame:
            f.update({k: _num(cam[k]) for k in INTRINSIC_KEYS})
        out_frames.append(f)
    out.update({
        "hnerf_kind": kind,
        "aabb": [[float(v) for v in row] for row in np.asarray(aabb)],
        "normalization": normalization,
        "per_frame_intrinsics": per_frame,
        "capture_source": source,
    })
    if depth_scale is not None:
        out["depth_scale"] = float(depth_scale)
    if split is not None:
        out["train_filenames"], out["test_filenames"] = list(split[0]), list(split[1])
    out["frames"] = out_frames
    return out


def _num(v):
    return int(v) if isinstance(v, (int, np.integer)) else float(v)
