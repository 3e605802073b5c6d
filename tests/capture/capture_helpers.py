"""Helpers shared by the capture tests (imported as ``capture_helpers``; pytest puts this folder on the path)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image


def need(path: Path) -> Path:
    """``path``, or skip the test when that dataset file is missing."""
    if not path.exists():
        pytest.skip(f"dataset file missing: {path}")
    return path


def texture(w: int = 64, h: int = 48, seed: int = 0) -> Image.Image:
    """A random RGB texture (sharp)."""
    rng = np.random.default_rng(seed)
    return Image.fromarray(rng.integers(0, 256, (h, w, 3), dtype=np.uint8))


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """4x4 camera-to-world, OpenGL axes (camera looks along -z), at ``eye`` looking at ``target``."""
    eye, target, up = (np.asarray(v, np.float64) for v in (eye, target, up))
    z = eye - target
    z /= np.linalg.norm(z)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, eye
    return m
