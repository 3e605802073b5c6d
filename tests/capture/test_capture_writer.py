"""Atomic scene writing, transforms.json layout, PLY round trip, health verdict, SfM pairing."""

from __future__ import annotations

import json

import numpy as np
import pytest

from heritage_nerf.capture.options import CaptureError, CaptureOptions
from heritage_nerf.capture.report import CaptureReport, check_health
from heritage_nerf.capture.sfm import SfmImage, camera_groups, image_pairs, weak_images
from heritage_nerf.capture.writer import SceneStaging, make_transforms, read_ply, write_ply

from capture_helpers import texture

CAM = {"camera_model": "OPENCV", "fl_x": 50.0, "fl_y": 50.0, "cx": 16.0, "cy": 12.0, "w": 32, "h": 24,
       "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0}


def _siblings(out):
    return sorted(p.name for p in out.parent.iterdir() if p.name != out.name and out.name in p.name)


def test_failure_inside_staging_leaves_nothing(tmp_path):
    out = tmp_path / "scene"
    with pytest.raises(RuntimeError):
        with SceneStaging(out) as stage:
            stage.write_image("a.png", texture(8, 8))
            raise RuntimeError("boom")
    assert not out.exists() and _siblings(out) == []


def test_commit_writes_the_scene(tmp_path):
    out = tmp_path / "scene"
    frames = [{"file_path": "images/a.png", "transform_matrix": np.eye(4).tolist()}]
    t = make_transforms(frames, [CAM], "object", np.array([[-1, -1, -1], [1, 1, 1]]), {"scale": 1.0}, "images")
    with SceneStaging(out) as stage:
        stage.write_image("a.png", texture(32, 24))
        stage.write_depth("a.png", np.full((24, 32), 1500, np.uint16))
        stage.commit(t, np.zeros((2, 3)), np.full((2, 3), 200), CaptureReport("images", "x", ok=True))
    assert _siblings(out) == []
    data = json.loads((out / "transforms.json").read_text())
    assert data["fl_x"] == 50.0 and data["w"] == 32 and data["ply_file_path"] == "sparse_points.ply"
    assert data["per_frame_intrinsics"] is False and "fl_x" not in data["frames"][0]
    assert json.loads((out / "capture_report.json").read_text())["ok"] is True
    assert np.load(out / "sparse_points.npy").shape == (2, 6)
    assert (out / "images" / "a.png").exists() and (out / "depth" / "a.png").exists()
    with pytest.raises(CaptureError, match="not empty"):
        SceneStaging(out)
    with SceneStaging(out, overwrite=True) as stage:
        stage.commit(t, np.zeros((1, 3)), np.zeros((1, 3)), CaptureReport("images", "y"))
    assert not (out / "images" / "a.png").exists() and _siblings(out) == []


def test_per_frame_intrinsics_when_cameras_differ():
    other = dict(CAM, fl_x=60.0, w=40)
    frames = [{"file_path": "images/a.png"}, {"file_path": "images/b.png"}]
    t = make_transforms(frames, [CAM, other], "object", np.zeros((2, 3)), {}, "images")
    assert t["per_frame_intrinsics"] is True
    assert t["frames"][1]["fl_x"] == 60.0 and t["frames"][1]["w"] == 40 and t["frames"][0]["w"] == 32


def test_ply_round_trip(tmp_path):
    pts = np.random.default_rng(0).normal(size=(7, 3)).astype(np.float32)
    cols = np.arange(21, dtype=np.uint8).reshape(7, 3)
    write_ply(tmp_path / "p.ply", pts, cols)
    p2, c2 = read_ply(tmp_path / "p.ply")
    np.testing.assert_array_equal(p2, pts)
    np.testing.assert_array_equal(c2, cols)


@pytest.mark.parametrize("n_in,n_reg,ok", [(9, 9, True), (10, 5, True), (10, 4, False), (3, 3, True), (4, 2, False)])
def test_health_verdict(n_in, n_reg, ok):
    r = CaptureReport("video", "v.mp4", images_in=n_in, images_registered=n_reg, matcher="sequential", points=50)
    if ok:
        check_health(r)
        assert r.ok
    else:
        with pytest.raises(CaptureError) as e:
            check_health(r)
        assert not r.ok and e.value.report is r
        text = " ".join(e.value.advice)
        assert "overlap" in text and "blur" in text and "--matcher exhaustive" in text and "--frames" in text


def test_image_pairs():
    assert len(image_pairs(6, "exhaustive")) == 15
    seq = image_pairs(30, "sequential", overlap=2, loop=2)
    assert (0, 1) in seq and (0, 2) in seq and (0, 3) not in seq  # neighbours within 2
    assert (0, 4) in seq and (0, 8) in seq and (0, 16) in seq  # quadratic: 2^k
    assert (0, 29) in seq and (1, 28) in seq  # loop closure between the ends
    assert all(i < j for i, j in seq) and len(seq) == len(set(seq))


def test_camera_groups():
    ims = [SfmImage("a", 4, 3, device=("A", "1", 4, 3)), SfmImage("b", 4, 3, device=("A", "1", 4, 3)),
           SfmImage("c", 3, 4, device=("A", "1", 3, 4)), SfmImage("d", 4, 3, device=("B", "2", 4, 3))]
    assert camera_groups(ims, "auto") == [[0, 1], [2], [3]]
    assert camera_groups(ims, "single") == [[0, 1, 2, 3]]
    assert camera_groups(ims, "per_image") == [[0], [1], [2], [3]]


def test_options_validate():
    CaptureOptions().validate()
    for bad in ({"matcher": "vocab"}, {"camera_model": "OPENCV_FISHEYE"}, {"max_size": 10}, {"kind": "x"}):
        with pytest.raises(CaptureError):
            CaptureOptions(**bad).validate()


def test_weak_registrations():
    # median of (1000, 900, 94, 1100) is 950 -> limit max(15, 95) = 95: only c is weak
    assert weak_images({"a": 1000, "b": 900, "c": 94, "d": 1100}) == ["c"]
    assert weak_images({"a": 40, "b": 30, "c": 10}) == ["c"]  # the floor of 15 points
    assert weak_images({"a": 5, "b": 1000}) == []  # too few images to judge


def _look_at_origin(angle_deg: float, radius: float = 4.0) -> np.ndarray:
    """An OpenGL camera on a circle in the xz-plane looking at the origin (-z is its axis)."""
    a = np.radians(angle_deg)
    o = radius * np.array([np.sin(a), 0.0, np.cos(a)])
    back = o / np.linalg.norm(o)
    right = np.cross([0.0, 1.0, 0.0], back)
    c2w = np.eye(4)
    c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3] = right, np.cross(back, right), back, o
    return c2w


def test_pose_pairs_match_neighbours_on_a_ring():
    from heritage_nerf.capture.sfm import pose_pairs

    # 20 cameras every 18 degrees around an object: with 2 neighbours each, every camera pairs with
    # the one on each side and nothing else (a camera across the ring is far and looks the other way)
    ring = np.stack([_look_at_origin(18 * i) for i in range(20)])
    pairs = pose_pairs(ring, neighbours=2)
    assert pairs == sorted({(min(i, (i + 1) % 20), max(i, (i + 1) % 20)) for i in range(20)})
    # few photos: every pair
    assert pose_pairs(ring[:5], neighbours=4) == [(i, j) for i in range(5) for j in range(i + 1, 5)]


def test_pose_pairs_forward_facing_by_distance():
    from heritage_nerf.capture.sfm import pose_pairs

    # a row of cameras 1 apart, all looking the same way: the axis term is 0, distance decides
    row = np.tile(np.eye(4), (6, 1, 1))
    row[:, 0, 3] = [0, 1, 2, 3, 4, 10]
    pairs = pose_pairs(row, neighbours=1)
    assert pairs == [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5)]  # (4, 5): camera 5's nearest is camera 4
