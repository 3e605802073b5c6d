"""Measurement maths by hand, and picking on a real baked asset."""

import math

import numpy as np
import pytest

from heritage_nerf.measure.geometry import MeasureError, angle, distance, height, measure, plane_from_points, polyline


def test_values_by_hand():
    assert distance([0, 0, 0], [3, 4, 12]) == pytest.approx(13.0)
    assert polyline([[0, 0, 0], [1, 0, 0], [1, 2, 0], [1, 2, 2]]) == pytest.approx(5.0)
    assert angle([1, 0, 0], [0, 0, 0], [0, 1, 0]) == pytest.approx(90.0)
    assert angle([1, 0, 0], [0, 0, 0], [1, 1, 0]) == pytest.approx(45.0)
    p, n = plane_from_points([[0, 0, 1], [1, 0, 1], [0, 1, 1]])
    assert np.allclose(n, [0, 0, 1]) and height([5, 5, 3.5], p, n) == pytest.approx(2.5)
    # a tilted plane x + z = 0 (normal (1, 0, 1)/sqrt 2): (1, 0, 1) is sqrt 2 above it
    assert height([1, 0, 1], [0, 0, 0], [1, 0, 1]) == pytest.approx(math.sqrt(2))
    assert measure("height", [[0, 0, 2]], {"point": [0, 0, 0], "normal": [0, 0, 3]}) == pytest.approx(2.0)


@pytest.mark.parametrize("call, words", [
    (lambda: distance([0, 0, 0], [0, 0, 0]), "same point"),
    (lambda: distance([0, 0, 0], [float("nan"), 0, 0]), "finite"),
    (lambda: measure("distance", [[0, 0, 0]]), "needs 2 points"),
    (lambda: measure("volume", [[0, 0, 0]]), "unknown measurement"),
    (lambda: measure("height", [[0, 0, 0]]), "ground plane"),
    (lambda: plane_from_points([[0, 0, 0], [1, 1, 1], [2, 2, 2]]), "one line"),
    (lambda: angle([0, 0, 0], [0, 0, 0], [1, 0, 0]), "vertex itself"),
])
def test_bad_points_are_refused(call, words):
    with pytest.raises(MeasureError, match=words):
        call()


def test_pick_lands_on_the_rendered_depth(export_asset):
    """Picked points lie on the reference renderer's depth at their pixels; sky gives no hit."""
    from pathlib import Path

    import torch

    from heritage_nerf.data import load_scene
    from heritage_nerf.measure.pick import pick_points
    from heritage_nerf.models.views import scene_camera
    from heritage_nerf.render import load_asset, render_asset

    asset_dir, data = export_asset, Path(__file__).resolve().parents[2] / "samples" / "lego_100"
    asset = load_asset(asset_dir)
    scene = load_scene(data, "test", 2)
    cam = scene_camera(scene, 0)
    r = render_asset(asset, cam, supersample=1)
    acc = r["acc"].numpy()
    ys, xs = np.nonzero(acc > 0.99)
    sel = np.linspace(0, len(xs) - 1, 6).astype(int)
    sky = np.argwhere(acc == 0)[0]
    px = np.concatenate([np.stack([xs[sel], ys[sel]], 1) + 0.5, [[sky[1] + 0.5, sky[0] + 0.5]]])
    pts, hit = pick_points(asset, cam, px)
    assert hit[:-1].all() and not hit[-1] and torch.isnan(pts[-1]).all()
    eye = cam.c2w[:3, 3].double()
    along = (pts[:-1] - eye).norm(dim=-1).numpy()
    assert np.allclose(along, r["depth"].numpy()[ys[sel], xs[sel]], rtol=1e-4)
