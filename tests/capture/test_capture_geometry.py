"""Pose conversion, Umeyama alignment and camera-model parameters, against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from heritage_nerf.capture.geometry import (
    c2w_opencv_to_opengl,
    camera_intrinsics,
    camera_params_string,
    umeyama,
    w2c_opencv_to_c2w_opengl,
)

RZ90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def test_identity_w2c_flips_y_and_z():
    np.testing.assert_allclose(w2c_opencv_to_c2w_opengl(np.eye(4)), np.diag([1.0, -1.0, -1.0, 1.0]))


def test_w2c_to_c2w_hand_computed():
    w2c = np.eye(4)
    w2c[:3, :3], w2c[:3, 3] = RZ90, [1.0, 2.0, 3.0]
    # R^T = [[0,1,0],[-1,0,0],[0,0,1]], centre -R^T t = (-2, 1, -3); columns y and z negated
    expected = np.array([[0, -1, 0, -2], [-1, 0, 0, 1], [0, 0, -1, -3], [0, 0, 0, 1]], float)
    c2w = w2c_opencv_to_c2w_opengl(w2c[:3])  # 3x4 accepted too
    np.testing.assert_allclose(c2w, expected, atol=1e-12)
    # a point 5 in front of the camera: OpenCV (0, 0, 5) == OpenGL (0, 0, -5), same world point
    world_cv = np.linalg.inv(w2c) @ [0, 0, 5, 1]
    np.testing.assert_allclose(c2w @ [0, 0, -5, 1], world_cv)
    np.testing.assert_allclose(world_cv[:3], [-2, 1, 2])


def test_batched_and_c2w_variant_agree():
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    w2c = np.eye(4)
    w2c[:3, :3], w2c[:3, 3] = q, rng.normal(size=3)
    a = w2c_opencv_to_c2w_opengl(np.stack([w2c, w2c]))
    b = c2w_opencv_to_opengl(np.linalg.inv(w2c))
    assert a.shape == (2, 4, 4)
    np.testing.assert_allclose(a[1], b, atol=1e-12)


def test_umeyama_hand_computed():
    src = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    dst = 2.0 * src @ RZ90.T + [1.0, 2.0, 3.0]
    s, r, t = umeyama(src, dst)
    assert s == pytest.approx(2.0)
    np.testing.assert_allclose(r, RZ90, atol=1e-12)
    np.testing.assert_allclose(t, [1, 2, 3], atol=1e-12)


def test_umeyama_noisy_and_never_a_reflection():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(50, 3))
    dst = 0.3 * src @ RZ90.T - 4.0 + rng.normal(scale=1e-3, size=(50, 3))
    s, r, t = umeyama(src, dst)
    assert s == pytest.approx(0.3, rel=1e-2)
    np.testing.assert_allclose(r, RZ90, atol=1e-2)
    mirrored = src * [1, 1, -1]
    _, r2, _ = umeyama(src, mirrored)
    assert np.linalg.det(r2) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        umeyama(src[:2], dst[:2])


@pytest.mark.parametrize(
    "model,params,expected",
    [
        ("OPENCV", [500, 510, 320, 240, 0.1, -0.2, 0.001, 0.002], (500, 510, 320, 240, 0.1, -0.2, 0.001, 0.002)),
        ("SIMPLE_RADIAL", [500, 320, 240, 0.05], (500, 500, 320, 240, 0.05, 0, 0, 0)),
        ("RADIAL", [500, 320, 240, 0.05, -0.01], (500, 500, 320, 240, 0.05, -0.01, 0, 0)),
        ("PINHOLE", [500, 510, 320, 240], (500, 510, 320, 240, 0, 0, 0, 0)),
        ("SIMPLE_PINHOLE", [500, 320, 240], (500, 500, 320, 240, 0, 0, 0, 0)),
    ],
)
def test_camera_intrinsics(model, params, expected):
    d = camera_intrinsics(model, params, 640, 480)
    got = tuple(d[k] for k in ("fl_x", "fl_y", "cx", "cy", "k1", "k2", "p1", "p2"))
    assert got == pytest.approx(expected)
    assert (d["w"], d["h"], d["camera_model"]) == (640, 480, model)


def test_camera_intrinsics_rejects_fisheye():
    with pytest.raises(ValueError):
        camera_intrinsics("OPENCV_FISHEYE", [1] * 8, 10, 10)


def test_camera_params_string():
    assert camera_params_string("OPENCV", 100.0, 64, 48) == "100,100,32,24,0,0,0,0"
    assert camera_params_string("SIMPLE_RADIAL", 100.0, 64, 48) == "100,32,24,0"
