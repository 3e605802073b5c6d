"""End to end on real data: ``hnerf process`` with photos, a video, RGB-D frames, and bad input.

Kept small for CI (images at most 640 px): statue (9 photos), a 16-frame fox video cut to 8 frames,
12 of the 7-Scenes frames. The full castle and fox-pose checks are in benchmarks/capture_bench.py.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from heritage_nerf.cli.main import main

from capture_helpers import need, texture

SMALL = ["--max-size", "640", "--max-features", "4096", "--quiet"]


def _leftovers(out):
    return [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]


def _check_scene(out, n_frames):
    t = json.loads((out / "transforms.json").read_text())
    assert len(t["frames"]) == n_frames
    for key in ("fl_x", "fl_y", "cx", "cy", "w", "h", "camera_model", "aabb", "hnerf_kind", "normalization"):
        assert key in t
    for f in t["frames"]:
        assert (out / f["file_path"]).exists()
        if t["capture_source"] != "rgbd":  # SfM: the track points as sparse depth, per image
            assert (out / f["sparse_depth_path"]).exists()
        m = np.array(f["transform_matrix"])
        np.testing.assert_allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-6)
    aabb = np.array(t["aabb"])
    assert np.all(aabb[0] < aabb[1]) and np.all(np.abs(aabb) <= 1.2 + 1e-9)
    assert (out / t["ply_file_path"]).exists() and (out / "capture_report.json").exists()
    assert _leftovers(out) == []
    return t


@pytest.mark.shared_data
def test_statue_photos_all_registered_with_a_skipped_truncated_file(statue_scene):
    out, printed = statue_scene
    t = _check_scene(out, 9)
    report = json.loads((out / "capture_report.json").read_text())
    assert report["images_in"] == 9 and report["images_registered"] == 9
    assert {s["file"] for s in report["skipped"]} == {"zz_truncated.jpg", "notes.txt"}
    assert report["mean_reprojection_error"] < 1.5
    assert set(report["timings"]) >= {"images", "features", "matching", "mapping"}
    assert t["camera_model"] == "OPENCV" and t["per_frame_intrinsics"] is False
    assert max(t["w"], t["h"]) == 640
    assert "registered       9" in printed
    # the trainer's reader accepts the scene
    from heritage_nerf.data.transforms import load_transforms

    scene = load_transforms(out / "transforms.json", split="all")
    assert scene.num_images == 9 and scene.kind == t["hnerf_kind"]


@pytest.mark.shared_data
def test_fox_video_registers_the_chosen_frames(fox_video, tmp_path):
    out = tmp_path / "fox"
    rc = main(["process", "--video", str(fox_video), "--out", str(out), "--frames", "8",
               "--camera-model", "SIMPLE_RADIAL", *SMALL])
    assert rc == 0
    report = json.loads((out / "capture_report.json").read_text())
    assert report["video"]["num_frames"] == 16 and len(report["video"]["indices"]) == 8
    assert report["video"]["indices"][0] in (0, 1) and report["video"]["indices"][-1] in (14, 15)
    assert report["images_registered"] >= 0.9 * 8 and report["matcher"] == "sequential"
    t = _check_scene(out, report["images_registered"])
    assert t["camera_model"] == "SIMPLE_RADIAL" and t["k2"] == 0.0 and t["p1"] == 0.0
    assert t["fl_x"] == t["fl_y"]


@pytest.mark.shared_data
def test_rgbd_subset_has_metric_depth(datasets, tmp_path):
    src = need(datasets / "7scenes_redkitchen_tsdf_fusion" / "data")
    out = tmp_path / "kitchen"
    assert main(["process", "--rgbd", str(src), "--out", str(out), "--frames", "12", "--quiet"]) == 0
    t = _check_scene(out, 12)
    # 7-Scenes' published K (585 px) is its depth camera's: the colour frames get the colour camera's
    assert t["hnerf_kind"] == "room" and t["fl_x"] == 525.0 and t["cx"] == 320.0
    assert t["depth_scale"] == pytest.approx(t["normalization"]["scale"])
    f0 = t["frames"][0]
    from PIL import Image

    from heritage_nerf.capture.rgbd import SEVEN_SCENES_COLOR_K, SEVEN_SCENES_DEPTH_K, reproject_depth

    written = np.array(Image.open(out / f0["depth_file_path"]))
    original = np.array(Image.open(src / "frame-000000.depth.png"))
    assert written.dtype == np.uint16
    # millimetres, 0 = invalid, seen from the colour camera
    np.testing.assert_array_equal(written, reproject_depth(original, SEVEN_SCENES_DEPTH_K, SEVEN_SCENES_COLOR_K))
    # a valid depth pixel back-projects to the same world point as in the source (metres -> normalised);
    # the centre pixel is the same pixel in both cameras
    pose = np.loadtxt(src / "frame-000000.pose.txt")
    v, u = 240, 320
    z = original[v, u] / 1000.0
    assert z > 0 and written[v, u] == original[v, u]
    cam_cv = np.array([(u + 0.5 - 320) / 585 * z, (v + 0.5 - 240) / 585 * z, z])
    world_src = pose[:3, :3] @ cam_cv + pose[:3, 3]
    n = t["normalization"]
    world_n = n["scale"] * (np.array(n["rotation"]) @ world_src + np.array(n["translation"]))
    c2w = np.array(f0["transform_matrix"])
    z_n = written[v, u] / 1000.0 * t["depth_scale"]
    cam_gl = np.array([cam_cv[0] / z * z_n, -cam_cv[1] / z * z_n, -z_n])
    np.testing.assert_allclose(c2w[:3, :3] @ cam_gl + c2w[:3, 3], world_n, atol=1e-3)  # pose snapped to SO(3)


def _fails(argv, capsys, match):
    out = argv[argv.index("--out") + 1]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "hnerf process: error:" in err and match in err
    from pathlib import Path

    assert not Path(out).exists() and _leftovers(Path(out)) == []
    return err


def test_bad_inputs_exit_2_and_leave_nothing(tmp_path, capsys):
    out = str(tmp_path / "scene")
    empty = tmp_path / "empty"
    empty.mkdir()
    _fails(["process", "--images", str(empty), "--out", out, "--quiet"], capsys, "is empty")

    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "a.txt").write_text("hello")
    (junk / "b.pdf").write_bytes(b"%PDF-1.4 not really")
    _fails(["process", "--images", str(junk), "--out", out, "--quiet"], capsys, "no usable image")

    cut = tmp_path / "cut"
    cut.mkdir()
    texture(64, 48).save(tmp_path / "x.jpg", quality=95)
    (cut / "x.jpg").write_bytes((tmp_path / "x.jpg").read_bytes()[:300])
    err = _fails(["process", "--images", str(cut), "--out", out, "--quiet"], capsys, "no usable image")
    assert "x.jpg: unreadable" in err  # listed in the report

    bad_video = tmp_path / "bad.mp4"
    bad_video.write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(range(256)) * 8)
    _fails(["process", "--video", str(bad_video), "--out", out, "--quiet"], capsys, "cannot decode video")

    two = tmp_path / "two"
    two.mkdir()
    texture(64, 48, seed=1).save(two / "temple.jpg")
    texture(48, 64, seed=2).save(two / "carving.png")
    err = _fails(["process", "--images", str(two), "--out", out, "--quiet"], capsys, "only 2 usable image")
    assert "overlap" in err

    not_rgbd = tmp_path / "not_rgbd"
    not_rgbd.mkdir()
    _fails(["process", "--rgbd", str(not_rgbd), "--out", out, "--quiet"], capsys, "not an RGB-D capture")


@pytest.mark.shared_data
def test_unrelated_photos_fail_in_sfm(datasets, tmp_path, capsys):
    src = tmp_path / "mixed"
    src.mkdir()
    for p in ("sceaux_castle/images/100_7100.JPG", "instant_ngp_fox/fox/images/0001.jpg",
              "vggsfm_examples/statue/images/000.jpg", "nerf_llff_data/fern/images_8/image000.png"):
        if (datasets / p).exists():
            shutil.copy(datasets / p, src / p.replace("/", "_"))
    if len(list(src.iterdir())) < 3:
        pytest.skip("need three unrelated photos from the shared datasets")
    out = str(tmp_path / "scene")
    err = _fails(["process", "--images", str(src), "--out", out, "--max-size", "320", "--quiet"], capsys,
                 "no scene was written")
    assert "overlap" in err
