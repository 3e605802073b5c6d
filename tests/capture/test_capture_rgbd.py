"""RGB-D layouts on synthetic frames: ScanNet export (colour larger than depth), invalid poses, depth."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from heritage_nerf.capture import CaptureError, CaptureOptions, process_rgbd
from heritage_nerf.capture.rgbd import backproject, find_frames

from capture_helpers import texture


def _scannet(root, n=5, bad=(2,), size=(64, 48)):
    w, h = size
    for d in ("color", "depth", "pose", "intrinsic"):
        (root / d).mkdir(parents=True)
    k = np.array([[50.0 * w / 64, 0, w / 2, 0], [0, 50.0 * w / 64, h / 2, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    np.savetxt(root / "intrinsic" / "intrinsic_depth.txt", k)
    for i in range(n):
        texture(2 * w, 2 * h, seed=i).save(root / "color" / f"{i}.jpg")  # colour at twice the depth size
        depth = np.full((h, w), 2000, np.uint16)
        depth[:4] = 0  # invalid rows
        Image.fromarray(depth).save(root / "depth" / f"{i}.png")
        pose = np.eye(4)
        pose[:3, 3] = [0.1 * i, 0.0, 0.0]
        if i in bad:
            pose[0, 0] = -np.inf  # ScanNet marks lost tracking like this
        np.savetxt(root / "pose" / f"{i}.txt", pose)
    return root


def test_scannet_layout(tmp_path):
    src = _scannet(tmp_path / "scan")
    frames, skipped, layout = find_frames(src)
    assert layout == "scannet" and len(frames) == 4
    assert skipped == [{"file": "pose/2.txt", "reason": "pose is not a finite rigid 4x4 matrix"}]
    out = tmp_path / "scene"
    report = process_rgbd(src, out, CaptureOptions())
    t = json.loads((out / "transforms.json").read_text())
    assert report.images_in == 4 and t["hnerf_kind"] == "room"
    assert (t["w"], t["h"], t["fl_x"], t["cx"]) == (64, 48, 50.0, 32.0)  # colour brought to the depth size
    assert Image.open(out / t["frames"][0]["file_path"]).size == (64, 48)
    d = np.array(Image.open(out / t["frames"][0]["depth_file_path"]))
    assert d.dtype == np.uint16 and (d[:4] == 0).all() and (d[4:] == 2000).all()


def test_max_size_scales_depth_and_intrinsics(tmp_path):
    src = _scannet(tmp_path / "scan", bad=(), size=(128, 96))  # fl 100, c (64, 48)
    out = tmp_path / "scene"
    process_rgbd(src, out, CaptureOptions(max_size=64, frames=3))
    t = json.loads((out / "transforms.json").read_text())
    assert len(t["frames"]) == 3
    assert (t["w"], t["h"], t["fl_x"], t["fl_y"], t["cx"], t["cy"]) == (64, 48, 50.0, 50.0, 32.0, 24.0)
    d = np.array(Image.open(out / t["frames"][0]["depth_file_path"]))
    assert d.shape == (48, 64) and (d[:2] == 0).all() and (d[2:] == 2000).all()  # nearest, 0 stays 0


def test_backproject_hand_computed():
    depth = np.zeros((4, 4), np.uint16)
    depth[2, 2] = 3000  # pixel centre (2.5, 2.5), 3 m
    k = np.array([[2.0, 0, 2.5], [0, 2.0, 0.5], [0, 0, 1]])
    pose = np.eye(4)
    pose[:3, 3] = [1.0, 0, 0]
    pts, _ = backproject(depth, k, pose, stride=1)
    # x = (2.5 - 2.5) / 2 * 3 = 0, y = (2.5 - 0.5) / 2 * 3 = 3, z = 3; then + (1, 0, 0)
    np.testing.assert_allclose(pts, [[1.0, 3.0, 3.0]])


def test_too_few_frames(tmp_path):
    src = _scannet(tmp_path / "scan", n=3, bad=(0, 1))
    with pytest.raises(CaptureError, match="only 1 usable RGB-D frame"):
        process_rgbd(src, tmp_path / "scene")
    assert not (tmp_path / "scene").exists()


def test_reproject_depth_hand_computed():
    from heritage_nerf.capture.rgbd import reproject_depth

    depth = np.zeros((4, 4), np.uint16)
    depth[2, 3] = 1500  # centre (3.5, 2.5): x = (3.5 - 2) / 2 = 0.75, y = (2.5 - 2) / 2 = 0.25
    depth[2, 2] = 900  # centre (2.5, 2.5): x = 0.25 -> u' = floor(0.25 + 2) = 2 as well: nearer wins
    k_from = np.array([[2.0, 0, 2], [0, 2.0, 2], [0, 0, 1]])
    k_to = np.array([[1.0, 0, 2], [0, 1.0, 2], [0, 0, 1]])  # a wider lens at the same centre
    out = reproject_depth(depth, k_from, k_to)
    # u' = floor(0.75 * 1 + 2) = 2, v' = floor(0.25 + 2) = 2 for both
    assert out[2, 2] == 900 and int((out > 0).sum()) == 1


def _seven(root, k, n=4, size=(64, 48)):
    w, h = size
    root.mkdir(parents=True)
    np.savetxt(root / "camera-intrinsics.txt", k)
    for i in range(n):
        texture(w, h, seed=i).save(root / f"frame-{i:06d}.color.png")
        Image.fromarray(np.full((h, w), 2000, np.uint16)).save(root / f"frame-{i:06d}.depth.png")
        pose = np.eye(4)
        pose[:3, 3] = [0.1 * i, 0.0, 0.0]
        np.savetxt(root / f"frame-{i:06d}.pose.txt", pose)
    return root


def test_seven_scenes_colour_frames_get_the_colour_cameras_focal(tmp_path):
    """7-Scenes' published K (585) is its depth camera's: the colour frames get 525 and each depth
    map is reprojected into the colour camera (a wider view: its border has no depth)."""
    from heritage_nerf.capture.rgbd import SEVEN_SCENES_DEPTH_K

    src = _seven(tmp_path / "seven", SEVEN_SCENES_DEPTH_K, size=(640, 480))
    report = process_rgbd(src, tmp_path / "scene", CaptureOptions(max_size=640))
    t = json.loads((tmp_path / "scene" / "transforms.json").read_text())
    assert (t["fl_x"], t["fl_y"], t["cx"], t["cy"]) == (525.0, 525.0, 320.0, 240.0)
    assert report.extra["color_camera"] == {"focal_px": 525.0, "depth_focal_px": 585.0,
                                            "depth": "reprojected into the colour camera"}
    d = np.array(Image.open(tmp_path / "scene" / t["frames"][0]["depth_file_path"]))
    # the depth camera's edges (u + 0.5 = 0, v + 0.5 = 0) land at 320 - 320 * 525 / 585 = 32.8 and
    # 240 - 240 * 525 / 585 = 24.6 px of the colour image
    assert (d[:, :32] == 0).all() and (d[:, 608:] == 0).all() and (d[:24] == 0).all() and (d[456:] == 0).all()
    assert (d[26:454, 34:606] == 2000).all()
    # --color-focal 0: the file's K for both, the depth as it was
    process_rgbd(src, tmp_path / "same", CaptureOptions(max_size=640, color_focal=0))
    t0 = json.loads((tmp_path / "same" / "transforms.json").read_text())
    assert t0["fl_x"] == 585.0
    assert (np.array(Image.open(tmp_path / "same" / t0["frames"][0]["depth_file_path"])) == 2000).all()


def test_other_intrinsics_are_used_for_both_unless_told(tmp_path):
    k = np.array([[100.0, 0, 32], [0, 100.0, 24], [0, 0, 1]])
    src = _seven(tmp_path / "other", k)
    process_rgbd(src, tmp_path / "scene", CaptureOptions())
    assert json.loads((tmp_path / "scene" / "transforms.json").read_text())["fl_x"] == 100.0
    process_rgbd(src, tmp_path / "told", CaptureOptions(color_focal=80.0))
    assert json.loads((tmp_path / "told" / "transforms.json").read_text())["fl_x"] == 80.0
