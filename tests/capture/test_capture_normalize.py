"""Normalisation into the training cube: round trip, up -> +z, box of the points, scene kind."""

from __future__ import annotations

import numpy as np
import pytest

from heritage_nerf.capture.normalize import (
    Normalization,
    compute_normalization,
    focus_point,
    guess_kind,
    rotation_to_z,
)

from capture_helpers import look_at

RZ90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def test_round_trip_hand_computed():
    n = Normalization(scale=2.0, rotation=RZ90, translation=np.array([1.0, 0.0, 0.0]))
    # R (1,0,0) = (0,1,0); + t = (1,1,0); * 2 = (2,2,0)
    np.testing.assert_allclose(n.apply_points([1.0, 0.0, 0.0]), [2, 2, 0])
    np.testing.assert_allclose(n.invert_points([2.0, 2.0, 0.0]), [1, 0, 0])
    x = np.random.default_rng(0).normal(size=(20, 3))
    np.testing.assert_allclose(n.invert_points(n.apply_points(x)), x, atol=1e-12)


def test_apply_c2w_moves_centre_and_keeps_rotation_orthonormal():
    n = Normalization(scale=0.5, rotation=RZ90, translation=np.array([0.0, 2.0, 0.0]))
    c2w = look_at([3, 0, 0], [0, 0, 0])
    out = n.apply_c2w(c2w)
    np.testing.assert_allclose(out[:3, 3], n.apply_points(c2w[:3, 3]))
    np.testing.assert_allclose(out[:3, :3] @ out[:3, :3].T, np.eye(3), atol=1e-12)
    # a point 2 in front of the camera lands where the normalisation puts it
    p_world = c2w @ [0, 0, -2, 1]
    p_out = out[:3, :3] @ np.array([0, 0, -2]) * n.scale + out[:3, 3]
    np.testing.assert_allclose(p_out, n.apply_points(p_world[:3]))


@pytest.mark.parametrize("up", [[0, 1, 0], [1, 1, 1], [0, 0, 1], [0, 0, -1], [0.3, -0.9, 0.1]])
def test_rotation_to_z(up):
    r = rotation_to_z(np.array(up, float))
    np.testing.assert_allclose(r @ (np.array(up) / np.linalg.norm(up)), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_focus_point_of_axes_through_one_point():
    centres = np.array([[3.0, 0, 0], [0, 3.0, 0], [0, 0, 3.0]])
    target = np.array([1.0, 1.0, 1.0])
    np.testing.assert_allclose(focus_point(centres, target - centres), target, atol=1e-12)


def _orbit(centre, radius, n=12, up=(0, 1, 0)):
    centre = np.asarray(centre, float)
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    eyes = centre + radius * np.stack([np.cos(a), 0.3 * np.ones_like(a), np.sin(a)], 1)
    return np.stack([look_at(e, centre, up) for e in eyes])


def test_object_orbit_normalised_into_the_cube():
    centre = np.array([10.0, -3.0, 5.0])
    c2w = _orbit(centre, 4.0)  # world up is +y
    rng = np.random.default_rng(0)
    obj = centre + rng.uniform(-0.5, 0.5, size=(4000, 3)) * [1.0, 2.0, 1.0]  # tall object, half-height 1
    far = centre + rng.normal(scale=50.0, size=(40, 3))  # background / outliers
    points = np.concatenate([obj, far])
    assert guess_kind(c2w) == "object"
    norm, aabb = compute_normalization(c2w, points, "object")
    c2w_n = norm.apply_c2w(c2w)
    up = c2w_n[:, :3, 1].mean(0)
    np.testing.assert_allclose(up / np.linalg.norm(up), [0, 0, 1], atol=1e-6)  # world +y became +z
    p = norm.apply_points(obj)
    lo, hi = np.percentile(p, [2, 98], axis=0)
    assert hi[2] == pytest.approx(1.0, abs=0.02) and lo[2] == pytest.approx(-1.0, abs=0.02)
    np.testing.assert_allclose(norm.apply_points(centre), [0, 0, 0], atol=0.05)
    assert aabb[1][2] == pytest.approx(1.1, abs=1e-9) and aabb[0][2] == pytest.approx(-1.1, abs=1e-9)
    assert np.all(np.abs(aabb) <= 1.2)
    assert norm.scale == pytest.approx(1.0 / (0.98 * 1.0), rel=0.03)  # object half-height 1 in source units


def test_room_box_contains_the_cameras_and_forward_is_detected():
    rng = np.random.default_rng(0)
    inward = _orbit([0, 0, 0], 3.0)
    outward = inward.copy()
    outward[:, :3, :3] = inward[:, :3, :3] @ np.diag([-1.0, 1.0, -1.0])  # turned round: looking out
    assert guess_kind(outward) == "room"
    walls = rng.uniform(-6, 6, size=(2000, 3))
    norm, aabb = compute_normalization(outward, walls, "room")
    cams = norm.apply_points(outward[:, :3, 3])
    assert np.all(cams >= aabb[0]) and np.all(cams <= aabb[1])
    forward = np.stack([look_at([x, 0, 5], [x, 0, 0]) for x in np.linspace(-1, 1, 6)])
    assert guess_kind(forward) == "forward"


def test_a_wide_arc_facing_a_facade_is_an_object_not_forward_facing():
    # photos walked along a 50-degree arc in front of a façade, all looking at its centre: the
    # mean view direction is 0.97 long, but the end views turn 25 degrees from it
    angles = np.radians(np.linspace(-25, 25, 9))
    eyes = np.stack([10 * np.sin(angles), np.zeros_like(angles), 10 * np.cos(angles)], -1)
    arc = np.stack([look_at(e, [0, 0, 0]) for e in eyes])
    assert np.linalg.norm((-arc[:, :3, 2]).mean(0)) > 0.9
    assert guess_kind(arc) == "object"
    narrow = np.stack([look_at(e * [0.2, 1, 1], [0, 0, 0]) for e in eyes])  # a few degrees apart
    assert guess_kind(narrow) == "forward"
