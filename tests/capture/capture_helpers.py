"""Helpers shared by the capture tests (imported as ``capture_helpers``; pytest puts this folder on the path)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from heritage_nerf.render import camera_path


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
    return camera_path.look_at(eye, target, up)
