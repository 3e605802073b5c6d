"""The sky's pages in a real Chromium (docs/asset-format.md, "The sky"): from inside its cube the
viewer draws them as the reference renderer does; from outside it hides them, so the scene is not
shut in a box. Skipped without Chromium + playwright, as the other browser tests."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from heritage_nerf.viewer.browser import unavailable

_WHY = unavailable()
pytestmark = pytest.mark.skipif(_WHY is not None, reason=f"browser tests need Chromium + playwright: {_WHY}")

P = 3
SIZE = 96
FOV = 60.0


def _fixtures():
    spec = importlib.util.spec_from_file_location("web_fixtures_sky", Path(__file__).with_name("conftest.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _sky_faces():
    """Six uniform faces, each its own colour (features 0-2 are the colour: conftest's MLP)."""
    f0 = np.zeros((6, P, P, 4), np.uint8)
    f1 = np.zeros((6, P, P, 4), np.uint8)
    for i in range(6):
        f0[i] = (30 + 35 * i, 220 - 30 * i, 60 + 25 * (i % 3), 255)
    return f0, f1


def _camera(x: float, y: float, z: float):
    """Looking straight down from (x, y, z), OpenGL axes = world axes."""
    import torch

    from heritage_nerf.models.views import Camera

    c2w = torch.eye(4, dtype=torch.float64)
    c2w[:3, 3] = torch.tensor([x, y, z], dtype=torch.float64)
    f = SIZE / 2 / math.tan(math.radians(FOV) / 2)
    return c2w, Camera(c2w.float(), torch.tensor([f, f, SIZE / 2, SIZE / 2]), SIZE, SIZE)


def test_the_viewer_draws_the_sky_from_inside_and_hides_it_from_outside(browser, tmp_path):
    from heritage_nerf.files import to_uint8
    from heritage_nerf.render import load_asset, render_asset

    fx = _fixtures()
    f0, f1 = _sky_faces()
    with_sky = fx.make_quad_asset(tmp_path / "sky", P, sky=(4.0, f0, f1))
    without = fx.make_quad_asset(tmp_path / "plain", P)
    # inside: the quad in the middle, the floor (z = -4) around it and a strip of the x = +4 wall
    c_in, cam_in = _camera(0.35, -0.2, 2.6)
    # outside the cube, above it: the sky's top face would hide everything
    c_out, cam_out = _camera(0.1, 0.05, 9.0)
    sky_asset = load_asset(with_sky)
    want_in = to_uint8(render_asset(sky_asset, cam_in)["rgb"].clamp(0, 1))
    cov = render_asset(sky_asset, cam_in)["acc"]
    assert float(cov.min()) == 1.0  # the sky closes every ray
    plain_in = to_uint8(render_asset(load_asset(without), cam_in)["rgb"].clamp(0, 1))
    assert fx.psnr_u8(want_in, plain_in) < 20.0, "the sky must change the inside view"
    want_out = to_uint8(render_asset(load_asset(without), cam_out)["rgb"].clamp(0, 1))
    picks: list = []
    got_in, got_out = fx.viewer_shots(browser, with_sky, [c_in, c_out], FOV, SIZE, picks)
    # the sky is drawn but is no surface to measure on: the corner (sky only) picks nothing, the
    # centre picks the quad at z = 0
    assert picks[0] is None, picks
    assert picks[1] is not None and abs(picks[1]["point"][2]) < 1e-3, picks
    # and so does the Python replica
    from heritage_nerf.measure.pick import pick_points

    pts, hit = pick_points(sky_asset, cam_in, [[2.5, 2.5], [48.5, 48.5]])
    assert hit.tolist() == [False, True] and abs(float(pts[1, 2])) < 1e-4
    scores = {"inside": fx.psnr_u8(got_in, want_in), "outside": fx.psnr_u8(got_out, want_out)}
    print("viewer vs reference (dB):", {k: round(v, 2) for k, v in scores.items()})
    # (edges between faces of different colours are where a rasteriser and the reference may part)
    assert scores["inside"] >= 35.0, scores
    assert scores["outside"] >= 35.0, scores
