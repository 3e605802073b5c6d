"""The bundled demo sample ``samples/lego_100`` (loads without ../shared)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from heritage_nerf.data import load_scene

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "lego_100"


@pytest.mark.parametrize("split, n", [("train", 100), ("val", 10), ("test", 25)])
def test_sample_loads(split, n):
    s = load_scene(SAMPLE, split)
    assert s.images.shape == (n, 100, 100, 3) and s.masks.shape == (n, 100, 100)
    fx = 50.0 / math.tan(0.5 * 0.6911112070083618)
    assert torch.allclose(s.intrinsics[0], torch.tensor([fx, fx, 50.0, 50.0]))
    assert s.meta["format"] == "blender" and torch.equal(s.background, torch.ones(3))
    assert 0.0 < float(s.masks.mean()) < 0.5  # the lego covers part of each view


def test_sample_is_small_and_attributed():
    size = sum(p.stat().st_size for p in SAMPLE.rglob("*") if p.is_file())
    assert size < 3e6
    text = (SAMPLE / "SOURCE.md").read_text()
    assert "CC BY-NC" in text and "Heinzelnisse" in text and "Mildenhall" in text


@pytest.mark.shared_data
@pytest.mark.parametrize("split", ["train", "val", "test"])
def test_sample_equals_shared_lego_downscaled_8x(split, lego8):
    a, b = load_scene(SAMPLE, split), lego8(split)
    assert a.names == b.names
    assert torch.equal(a.c2w, b.c2w) and torch.allclose(a.intrinsics, b.intrinsics)
    assert float((a.images - b.images).abs().max()) <= 1.0 / 255
    assert float((a.masks - b.masks).abs().max()) <= 0.5 / 255 + 1e-6
