"""capture/posed: a transforms.json with poses -> the same cameras plus SfM sparse depth."""

from __future__ import annotations

import json
import math
import shutil
import zlib  # noqa: F401  (before pycolmap; see heritage_nerf.capture.sfm)

import numpy as np
import pytest

from heritage_nerf.capture.normalize import point_box
from heritage_nerf.capture.options import CaptureError, CaptureOptions
from heritage_nerf.capture.posed import align_points, process_posed


def _rot_z(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1.0]])


def test_points_follow_the_similarity_of_the_cameras():
    rng = np.random.default_rng(0)
    sfm = np.tile(np.eye(4), (5, 1, 1))
    sfm[:, :3, 3] = rng.normal(size=(5, 3))
    pts = rng.normal(size=(20, 3))
    s, r, t = 2.5, _rot_z(30), np.array([1.0, -2.0, 0.5])
    given = sfm.copy()
    given[:, :3, 3] = s * sfm[:, :3, 3] @ r.T + t
    out, fit = align_points(sfm, given, pts)
    assert np.allclose(out, s * pts @ r.T + t) and abs(fit["scale"] - s) < 1e-9
    assert fit["median_shift"] < 1e-9 and fit["max_shift"] < 1e-9
    given[0, :3, 3] += 1.0  # one camera off by 1: its residual shows, as a share of the spread
    assert align_points(sfm, given, pts)[1]["max_shift"] > 0.05


def test_point_box_of_a_room_takes_in_its_cameras():
    pts = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)] * 5, np.float64)
    c2w = np.tile(np.eye(4), (2, 1, 1))
    c2w[0, :3, 3], c2w[1, :3, 3] = (3, 0, 0), (0, 0, -2)
    # the 2nd-98th percentile of +-1 is +-1; with the cameras x reaches 3 and z -2: largest side
    # 4, padded by 0.1 * 4 / 2 = 0.2 on every side
    assert np.allclose(point_box(pts, c2w, "room"), [[-1.2, -1.2, -2.2], [3.2, 1.2, 1.2]])
    assert np.allclose(point_box(pts, c2w, "forward"), [[-1.1, -1.1, -1.1], [1.1, 1.1, 1.1]])


@pytest.fixture(scope="module")
def posed_statue(statue_scene, tmp_path_factory):
    """The processed statue's photos and cameras, moved by a known similarity (scale 2, 40 degrees
    about z, a shift) and stripped of what SfM gave (box, sparse depth): a posed scene from elsewhere."""
    scene, _ = statue_scene
    src = tmp_path_factory.mktemp("posed") / "in"
    shutil.copytree(scene / "images", src / "photos")
    data = json.loads((scene / "transforms.json").read_text())
    move = np.eye(4)
    move[:3, :3], move[:3, 3] = 2.0 * _rot_z(40), (0.5, 1.0, -3.0)
    for fr in data["frames"]:
        m = move @ np.asarray(fr["transform_matrix"])
        m[:3, :3] /= 2.0  # a pose keeps a rotation
        fr["transform_matrix"] = m.tolist()
        fr["file_path"] = fr["file_path"].replace("images/", "photos/")
        fr.pop("sparse_depth_path", None)
    for key in ("aabb", "normalization", "train_filenames", "test_filenames", "ply_file_path", "capture_source"):
        data.pop(key, None)
    (src / "transforms.json").write_text(json.dumps(data))
    return src, data


@pytest.mark.shared_data
def test_posed_statue_keeps_its_cameras_and_gains_sparse_depth(posed_statue, tmp_path):
    from heritage_nerf.data import load_scene

    src, data = posed_statue
    out = tmp_path / "scene"
    report = process_posed(src / "transforms.json", out, CaptureOptions(max_size=640, max_features=4096))
    # the held-out photos (every 8th by name: the 1st and 9th of 9) are kept but given to SfM no more
    # than to training
    assert report.ok and report.images_registered == len(data["frames"]) - 2
    assert report.extra["held_out_not_in_sfm"] == 2
    assert report.matcher == "poses" and report.extra["pairs_matched"] == 21  # 7 photos: all pairs by pose
    assert report.extra["alignment"]["median_shift"] < 0.01 and abs(report.extra["alignment"]["scale"]) > 0
    written = json.loads((out / "transforms.json").read_text())
    assert written["capture_source"] == "posed" and "aabb" not in written  # an object: the trainer's estimate
    held = sorted(f["file_path"] for f in written["frames"])[::8]
    for a, b in zip(data["frames"], written["frames"]):
        assert np.array_equal(a["transform_matrix"], b["transform_matrix"])  # the cameras as given
        assert (out / b["file_path"]).is_file()
        assert ("sparse_depth_path" not in b) if b["file_path"] in held else (out / b["sparse_depth_path"]).is_file()
    # the depth samples agree with the given cameras (projected through them: 0.9 px median when
    # all 9 photos went to SfM, 2.0 with the 7 training ones, whose reconstruction is not the one
    # that made the given poses)
    assert report.extra["given_pose_reprojection_px"]["median"] < 3.0
    sample = np.load(out / next(f["sparse_depth_path"] for f in written["frames"] if "sparse_depth_path" in f))
    assert len(sample["depth"]) > 50 and (sample["depth"] > 0).all()
    scene = load_scene(out, "train", 2)
    assert scene.depths is not None and float((scene.depths > 0).float().mean()) > 0.001


@pytest.mark.shared_data
def test_poses_that_do_not_belong_to_their_photos_are_refused(posed_statue, tmp_path):
    src, data = posed_statue
    bad = json.loads(json.dumps(data))
    mats = [fr["transform_matrix"] for fr in bad["frames"]]
    for fr, m in zip(bad["frames"], mats[3:] + mats[:3]):  # every photo given another's pose
        fr["transform_matrix"] = m
    (src / "shuffled.json").write_text(json.dumps(bad))
    out = tmp_path / "scene"
    with pytest.raises(CaptureError, match="disagree"):
        process_posed(src / "shuffled.json", out, CaptureOptions(max_size=640, max_features=4096))
    assert not out.exists() and not list(tmp_path.glob(".scene*"))


def test_bad_posed_inputs_exit_2_and_leave_nothing(tmp_path, capsys):
    from heritage_nerf.cli.main import main

    out = tmp_path / "scene"
    assert main(["process", "--posed", str(tmp_path / "nope.json"), "--out", str(out), "--quiet"]) == 2
    assert "is not there" in capsys.readouterr().err
    (tmp_path / "t.json").write_text(json.dumps({"frames": [{"file_path": "missing.png", "transform_matrix": []}]}))
    assert main(["process", "--posed", str(tmp_path / "t.json"), "--out", str(out), "--quiet"]) == 2
    assert "none of the 1 listed image files exist" in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.glob(".scene*"))
