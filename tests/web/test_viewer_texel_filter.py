"""The viewer's bilinear texel filter in a real Chromium against the reference renderer, on a
hand-made one-quad asset whose 5 x 5 patch varies from texel to texel and has an empty column
(docs/asset-format.md, "Texel filter"): the canvas must match ``render_asset`` with the
manifest's bilinear filter, and not the nearest-texel reading (so the shader's path is the one
drawn). Skipped without Chromium + playwright, as the other browser tests."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from heritage_nerf.viewer.browser import unavailable

_WHY = unavailable()
pytestmark = pytest.mark.skipif(_WHY is not None, reason=f"browser tests need Chromium + playwright: {_WHY}")

P = 5
SIZE = 96


def _asset(root, texel_filter: str):
    """The one-quad asset of conftest.make_quad_asset with a 5 x 5 patch that varies from texel to
    texel, its last column empty, and an MLP that spreads features 0, 1 and 4 over the colours."""
    fixtures = _fixtures()
    f0 = np.zeros((1, P, P, 4), np.uint8)
    f1 = np.zeros((1, P, P, 4), np.uint8)
    for l in range(P):  # noqa: E741  (texel row)
        for k in range(P - 1):  # the last column is empty
            f0[0, l, k] = (30 + 60 * k, 20 + 50 * l, 200 - 40 * ((k + l) % 3), 90)
            f1[0, l, k] = (250 - 55 * k, 10 + 45 * ((k * l) % 5), 128, 40)
    w = np.zeros((11, 3))
    w[0, 0], w[1, 1], w[4, 2] = 5.0, 5.0, 5.0
    mlp = {"0_weights": w.tolist(), "0_bias": [-2.5, -2.5, -2.5], "obj_num": 1}
    return fixtures.make_quad_asset(root, P, f0, f1, mlp, texel_filter)


def _fixtures():
    spec = importlib.util.spec_from_file_location("web_fixtures_tf", Path(__file__).with_name("conftest.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_viewer_blends_texels_as_the_reference_renderer(browser, tmp_path):
    import torch

    from heritage_nerf.files import to_uint8
    from heritage_nerf.models.views import Camera
    from heritage_nerf.render import load_asset, render_asset

    fx = _fixtures()
    root = _asset(tmp_path / "bilinear", "bilinear")
    asset = load_asset(root)
    # looking straight down from z = 2.6 (the quad fills the middle of the view, the background
    # shows around it), OpenGL axes = world axes
    c2w = torch.eye(4, dtype=torch.float64)
    c2w[2, 3] = 2.6  # (its edges a quarter sub-pixel from any sub-sample: no rasteriser tie)
    fov = 60.0
    f = SIZE / 2 / math.tan(math.radians(fov) / 2)
    cam = Camera(c2w.float(), torch.tensor([f, f, SIZE / 2, SIZE / 2]), SIZE, SIZE)
    want = to_uint8(render_asset(asset, cam)["rgb"].clamp(0, 1))
    near = to_uint8(render_asset(asset, cam, texel_filter="nearest")["rgb"].clamp(0, 1))
    assert fx.psnr_u8(want, near) < 30.0, "the hand-made patch must read differently with the two filters"
    (got,) = fx.viewer_shots(browser, root, [c2w], fov, SIZE)
    scores = {"bilinear": fx.psnr_u8(got, want), "nearest": fx.psnr_u8(got, near)}
    print("viewer vs reference (dB):", {k: round(v, 2) for k, v in scores.items()})
    assert scores["bilinear"] >= 45.0, scores  # (75 dB here: the interior within one level)
    assert scores["nearest"] < scores["bilinear"] - 5.0, scores
