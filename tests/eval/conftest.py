"""Fixtures for the metric tests: shared data sets (skipped when absent) and LPIPS weights."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

REPO = Path(__file__).resolve().parents[2]


def shared_root() -> Path:
    """``$HNERF_SHARED`` if set, else ``<repo>/../shared`` (where CI lays a copy of shared/)."""
    env = os.environ.get("HNERF_SHARED")
    return Path(env) if env else REPO.parent / "shared"


def _load_rgb01(path: Path) -> torch.Tensor:
    """PNG -> [H,W,3] float64 in [0,1], alpha composited on white."""
    rgba = np.asarray(Image.open(path).convert("RGBA"), dtype=np.float64) / 255.0
    return torch.from_numpy(rgba[..., :3] * rgba[..., 3:] + (1.0 - rgba[..., 3:]))


@pytest.fixture(scope="session")
def load_rgb01():
    """The image loader the tests use (a fixture, so no test imports ``conftest`` by name)."""
    return _load_rgb01


@pytest.fixture(scope="session")
def datasets_dir() -> Path:
    d = shared_root() / "datasets"
    if not d.is_dir():
        pytest.skip(f"shared datasets not found at {d} (set HNERF_SHARED to the shared/ folder)")
    return d


@pytest.fixture(scope="session")
def lpips_examples(datasets_dir: Path) -> dict[str, Path]:
    d = datasets_dir / "lpips_examples"
    paths = {k: d / f"ex_{k}.png" for k in ("ref", "p0", "p1")}
    missing = [str(p) for p in paths.values() if not p.is_file()]
    if missing:
        pytest.skip(f"LPIPS example images missing: {', '.join(missing)}")
    return paths


@pytest.fixture(scope="session")
def lpips_weights_file() -> Path:
    from heritage_nerf.eval.lpips_weights import FETCH_HINT, weights_path

    p = weights_path()
    if not p.is_file():
        pytest.skip(f"LPIPS weights not fetched ({p} missing); {FETCH_HINT}")
    return p


@pytest.fixture(scope="session")
def lpips_model(lpips_weights_file: Path):
    from heritage_nerf.eval.lpips import LPIPS

    return LPIPS()


@pytest.fixture(scope="session")
def fake_weight_arrays() -> dict[str, np.ndarray]:
    """Random arrays in the cache layout: LPIPS code paths without the real weights."""
    from heritage_nerf.eval.lpips_weights import ALEX_CONVS

    rng = np.random.default_rng(0)
    out = {}
    for i, (c_out, c_in, k) in enumerate(ALEX_CONVS):
        fan_in = c_in * k * k
        w = rng.standard_normal((c_out, c_in, k, k)) / np.sqrt(fan_in)  # keeps activations O(1)
        out[f"conv{i}.weight"] = w.astype(np.float32)
        out[f"conv{i}.bias"] = np.zeros(c_out, np.float32)
        out[f"lin{i}.weight"] = rng.uniform(0, 1, (1, c_out, 1, 1)).astype(np.float32)
    return out
