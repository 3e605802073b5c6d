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
