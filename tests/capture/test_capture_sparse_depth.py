"""Sparse depth from SfM track points: hand-computed projections, weights, units, and the real thing.

The end-to-end case reads ``hnerf process`` run on the 9 statue photos at 640 px (the session's
``statue_scene``, shared with test_capture_process.py) and checks every written sample against the
written poses and points, and against pycolmap's own projection.
"""

from __future__ import annotations

import json
import zlib  # noqa: F401  (before pycolmap; see heritage_nerf.capture.sfm)

import numpy as np
import pytest

from heritage_nerf.capture.normalize import Normalization, rotation_to_z
from heritage_nerf.capture.sparse_depth import camera_points, confidence, frame_sparse_depth, project
from heritage_nerf.capture.writer import SceneStaging, make_transforms

CAM = {"fl_x": 100.0, "fl_y": 100.0, "cx": 50.0, "cy": 40.0, "w": 100, "h": 80,
       "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0}


def _at(eye) -> np.ndarray:
    """OpenGL camera-to-world with identity rotation (looks along world -z) at ``eye``."""
    m = np.eye(4)
    m[:3, 3] = eye
    return m


def test_known_point_projects_to_hand_computed_depth_and_pixel():
    # camera at (0, 0, 5) looking down -z; the point (0.4, -0.8, 1) is 4 in front of it, and in
    # OpenCV axes (y down) at (0.4, 0.8, 4): u = 100 * 0.1 + 50 = 60, v = 100 * 0.2 + 40 = 60
    c2w = _at([0.0, 0.0, 5.0])
    cam = camera_points(c2w, np.array([[0.4, -0.8, 1.0]]))
    np.testing.assert_allclose(cam, [[0.4, 0.8, 4.0]])
    np.testing.assert_allclose(project(cam, CAM), [[60.0, 60.0]])
    # k1 = 0.1: r^2 = 0.05, radial 1.005 -> (60.05, 60.1)
    np.testing.assert_allclose(project(cam, dict(CAM, k1=0.1)), [[60.05, 60.1]])
    # p1 = 0.01: x' = 0.1 + 2 * 0.01 * 0.02 = 0.1004, y' = 0.2 + 0.01 * (0.05 + 0.08) = 0.2013
    np.testing.assert_allclose(project(cam, dict(CAM, p1=0.01)), [[60.04, 60.13]])

    # a keypoint 1 px off the projection, point seen by 4 images: w = 1/(1+1) * (1 - 1/4) = 0.375
    points = np.array([[0.4, -0.8, 1.0], [0.0, 0.0, 6.0], [5.0, 0.0, 1.0]])
    xy = np.array([[61.0, 60.0], [50.0, 40.0], [175.0, 40.0]])  # 2nd: behind; 3rd: off the image
    out = frame_sparse_depth(c2w, CAM, xy, points, np.array([0, 1, 2]), np.array([4, 3, 3]))
    assert set(out) == {"uv", "depth", "weight", "error", "track_length", "point_index"}
    np.testing.assert_allclose(out["depth"], [4.0])
    np.testing.assert_allclose(out["uv"], [[61.0, 60.0]])
    np.testing.assert_allclose(out["error"], [1.0], atol=1e-6)
    np.testing.assert_allclose(out["weight"], [0.375], atol=1e-6)
    assert out["point_index"].tolist() == [0] and out["track_length"].tolist() == [4]


def test_depth_is_along_the_viewing_axis_of_a_rotated_camera():
    # camera at the origin looking along world +x (OpenGL -z = +x): columns right, up, back
    c2w = np.eye(4)
    c2w[:3, :3] = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # x_c=-y, y_c=z, z_c=-x
    cam = camera_points(c2w, np.array([[3.0, 1.0, 0.5]]))
    # right = -y: x = -1; up = z: y(OpenGL) = 0.5 -> OpenCV y = -0.5; depth = 3 (not the distance)
    np.testing.assert_allclose(cam, [[-1.0, -0.5, 3.0]])


def test_depth_is_in_normalised_world_units():
    # normalising by scale 0.25 (any rotation, translation) divides every z-depth by 4
    rng = np.random.default_rng(0)
    c2w = _at([0.3, -0.2, 8.0])
    points = rng.uniform(-1, 1, (20, 3))
    xy = project(camera_points(c2w, points), CAM)
    keep = (xy[:, 0] >= 0) & (xy[:, 0] < 100) & (xy[:, 1] >= 0) & (xy[:, 1] < 80)
    norm = Normalization(scale=0.25, rotation=rotation_to_z(np.array([0.2, 1.0, 0.1])),
                         translation=np.array([1.0, 2.0, -3.0]))
    tracks = np.full(20, 5)
    src = frame_sparse_depth(c2w, CAM, xy[keep], points, np.flatnonzero(keep), tracks)
    dst = frame_sparse_depth(norm.apply_c2w(c2w), CAM, xy[keep], norm.apply_points(points),
                             np.flatnonzero(keep), tracks)
    assert len(src["depth"]) == keep.sum() > 5
    np.testing.assert_allclose(dst["depth"], 0.25 * src["depth"], rtol=1e-5)
    np.testing.assert_allclose(dst["error"], 0.0, atol=1e-3)  # exact projections: no error
    np.testing.assert_allclose(dst["weight"], 0.8, atol=1e-5)  # 1 * (1 - 1/5)


def test_confidence_kernel():
    np.testing.assert_allclose(confidence([0.0, 1.0, 2.0, 4.0], [2, 2, 3, 10]),
                               [0.5, 0.25, 0.2 * 2 / 3, 0.9 / 17])


def test_writer_saves_npz_and_the_frame_key(tmp_path):
    samples = frame_sparse_depth(_at([0, 0, 5]), CAM, np.array([[60.0, 60.0]]), np.array([[0.4, -0.8, 1.0]]),
                                 np.array([0]), np.array([2]))
    with SceneStaging(tmp_path / "scene") as stage:
        rel = stage.write_sparse_depth("IMG_0001.JPG.png", samples)
        assert rel == "sparse_depth/IMG_0001.JPG.npz"
        with np.load(stage.tmp / rel) as z:
            np.testing.assert_array_equal(z["depth"], samples["depth"])
        frames = [{"file_path": "images/a.png", "transform_matrix": np.eye(4).tolist(), "sparse_depth_path": rel}]
        t = make_transforms(frames, [dict(CAM, camera_model="PINHOLE")], "object", np.array([[-1.0] * 3, [1.0] * 3]),
                            {}, "images")
        assert t["frames"][0]["sparse_depth_path"] == rel and "depth_scale" not in t


@pytest.mark.shared_data
def test_statue_sparse_depth_matches_the_written_poses(statue_scene):
    import pycolmap

    out, _ = statue_scene  # hnerf process on the 9 statue photos at 640 px (conftest)
    t = json.loads((out / "transforms.json").read_text())
    report = json.loads((out / "capture_report.json").read_text())
    points = np.load(out / "sparse_points.npy")[:, :3].astype(np.float64)
    k = [t[key] for key in ("fl_x", "fl_y", "cx", "cy", "k1", "k2", "p1", "p2")]
    camera = pycolmap.Camera(model="OPENCV", width=t["w"], height=t["h"], params=k)
    counts, rel, reproj = [], [], []
    for f in t["frames"]:
        with np.load(out / f["sparse_depth_path"]) as z:
            uv, depth, weight, idx = z["uv"], z["depth"], z["weight"], z["point_index"]
        counts.append(len(depth))
        assert len(depth) >= 50, f"{f['file_path']}: only {len(depth)} sparse depth samples"
        assert (depth > 0).all() and ((weight > 0) & (weight < 1)).all()
        assert ((uv >= 0) & (uv < [t["w"], t["h"]])).all()
        # independently: the written point in the written camera (OpenCV axes = OpenGL with y, z negated)
        c2w = np.array(f["transform_matrix"])
        cam = (np.linalg.inv(c2w) @ np.c_[points[idx], np.ones(len(idx))].T).T[:, :3] * [1, -1, -1]
        rel.append(np.abs(depth - cam[:, 2]) / cam[:, 2])
        reproj.append(np.linalg.norm(camera.img_from_cam(cam) - uv, axis=1))
    rel, reproj = np.concatenate(rel), np.concatenate(reproj)
    assert np.median(rel) < 1e-5 and rel.max() < 1e-3
    assert np.median(reproj) < 1.0  # the keypoints are where the written camera sees the points
    assert report["extra"]["sparse_depth"]["total"] == sum(counts)

    from heritage_nerf.data import load_scene

    scene = load_scene(out, split="all", downscale=2)
    valid = scene.depths > 0
    assert scene.depth_weights is not None and int(valid.sum()) > 0.8 * sum(counts)
    assert bool((scene.depth_weights[valid] > 0).all()) and bool((scene.depth_weights[~valid] == 0).all())
