"""Helpers for the scene-parser tests: tiny synthetic scenes and camera geometry checks."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image


def look_at(eye, target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """OpenGL camera-to-world at ``eye`` looking at ``target`` (camera -z towards it)."""
    eye, target, up = (np.asarray(v, np.float64) for v in (eye, target, up))
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross(up, back)
    right /= np.linalg.norm(right)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, np.cross(back, right), back, eye
    return m


def view_angles_deg(c2w: torch.Tensor, point: torch.Tensor) -> torch.Tensor:
    """Angle between each camera's viewing direction (-z) and the direction to ``point``."""
    fwd = -c2w[:, :3, 2].double()
    to = torch.nn.functional.normalize(point.double()[None] - c2w[:, :3, 3].double(), dim=-1)
    return torch.rad2deg(torch.arccos((fwd * to).sum(-1).clamp(-1, 1)))


def write_ring_scene(root: Path, n: int = 9, size=(6, 8), radius: float = 4.0, centre=(0.5, -0.2, 0.3),
                     mode: str = "RGB", extra_top: dict | None = None, per_frame=None) -> Path:
    """A ``transforms.json`` scene of ``n`` cameras on a ring looking at ``centre``; returns the json path."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "imgs").mkdir(exist_ok=True)
    h, w = size
    rng = np.random.default_rng(0)
    frames = []
    for i in range(n):
        a = 2 * math.pi * i / n
        eye = np.asarray(centre) + radius * np.array([math.cos(a), math.sin(a), 0.3])
        ch = 4 if mode == "RGBA" else 3
        Image.fromarray((rng.random((h, w, ch)) * 255).astype(np.uint8), mode).save(root / "imgs" / f"f{i:02d}.png")
        fr = {"file_path": f"imgs/f{i:02d}.png", "transform_matrix": look_at(eye, centre).tolist()}
        if per_frame:
            fr.update(per_frame(i, root))
        frames.append(fr)
    top = {"fl_x": 10.0, "fl_y": 11.0, "cx": 4.0, "cy": 3.0, "w": w, "h": h, "frames": frames, **(extra_top or {})}
    path = root / "transforms.json"
    path.write_text(json.dumps(top))
    return path


@pytest.fixture
def ring_scene(tmp_path):
    """Factory: ``ring_scene(**kwargs) -> json path`` in a fresh folder under ``tmp_path``."""
    count = iter(range(1000))
    return lambda **kw: write_ring_scene(tmp_path / f"scene{next(count)}", **kw)


class Geometry:
    """Camera helpers handed to tests as a fixture (so no test imports ``conftest`` by name)."""

    look_at = staticmethod(look_at)
    view_angles_deg = staticmethod(view_angles_deg)


@pytest.fixture(scope="session")
def geom() -> type[Geometry]:
    return Geometry


@pytest.fixture(scope="session")
def lego8(shared_datasets):
    """``lego8(split)``: the shared lego loaded at downscale 8 (100 px), cached for the session."""
    from heritage_nerf.data import load_scene

    cache = {}

    def get(split: str):
        if split not in cache:
            cache[split] = load_scene(shared_datasets / "nerf_synthetic" / "lego", split, downscale=8)
        return cache[split]

    return get
