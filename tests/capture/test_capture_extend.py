"""Photos added to a capture (capture/extend): the previous frame kept, the new photos registered."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from heritage_nerf.capture.extend import _split, align_to_previous, scene_extent
from heritage_nerf.capture.options import CaptureError, CaptureOptions
from heritage_nerf.capture.report import CaptureReport


def _c2w(centre, yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    m = np.eye(4)
    m[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    m[:3, 3] = centre
    return m


def test_alignment_undoes_a_similarity_of_the_reconstruction():
    # previous frame: four cameras; the new reconstruction has them scaled by 3, turned 90 degrees
    # about z and moved by (5, -2, 1) -- what a free SfM gauge may do -- plus one new camera
    old = {f"p{i}": _c2w(c, 0.3 * i) for i, c in enumerate([[1, 0, 0], [0, 1, 0], [-1, 0, 0.5], [0, -1, 0.2]])}
    R = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])

    def warp(m):
        out = m.copy()
        out[:3, :3] = R @ m[:3, :3]
        out[:3, 3] = 3.0 * R @ m[:3, 3] + [5, -2, 1]
        return out

    new = {k: warp(v) for k, v in old.items()}
    new["n0"] = warp(_c2w([0.5, 0.5, 0.1], 1.0))
    norm, shift = align_to_previous(new, old)
    assert shift["photos"] == 4 and shift["max"] < 1e-9
    for k, m in old.items():
        back = norm.apply_c2w(new[k])
        np.testing.assert_allclose(back, m, atol=1e-9)  # rotations too, not only centres
    np.testing.assert_allclose(norm.apply_c2w(new["n0"]), _c2w([0.5, 0.5, 0.1], 1.0), atol=1e-9)


def test_alignment_needs_three_previous_photos():
    old = {"a": _c2w([0, 0, 0], 0), "b": _c2w([1, 0, 0], 0), "c": _c2w([0, 1, 0], 0)}
    with pytest.raises(CaptureError, match="only 2 of the previous photos"):
        align_to_previous({"a": old["a"], "b": old["b"], "x": old["c"]}, old)


def test_extent_is_the_diagonal_of_box_and_cameras():
    aabb = np.array([[-1, -1, -1], [1, 1, 1.0]])
    assert scene_extent(aabb, np.array([[3, 1, 1.0]])) == pytest.approx(np.linalg.norm([4, 2, 2]))


def test_split_keeps_the_previous_held_out_photos_and_holds_out_new_ones():
    prev = {"test_filenames": ["images/a0.png"]}
    frames = [{"file_path": f"images/{n}.png"} for n in ("a0", "a1", "a2", "b0", "b1", "b2")]
    report = CaptureReport("images", "x")
    train, test = _split(prev, frames, {"a0.png", "a1.png", "a2.png"}, CaptureOptions(holdout=2), report)
    assert test == ["images/a0.png", "images/b0.png", "images/b2.png"]
    assert train == ["images/a1.png", "images/a2.png", "images/b1.png"]
    assert report.extra["held_out"]["images"] == ["a0.png", "b0.png", "b2.png"]


def test_adding_to_a_scene_that_is_not_from_photos_is_refused(tmp_path):
    from heritage_nerf.capture.extend import add_images

    scene = tmp_path / "scene"
    scene.mkdir()
    (scene / "transforms.json").write_text(json.dumps({"capture_source": "rgbd", "frames": []}))
    (tmp_path / "new").mkdir()
    with pytest.raises(CaptureError, match="not made from photos"):
        add_images(scene, tmp_path / "new", tmp_path / "out")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("keep_database", [True, False])
def test_castle_photos_added_register_into_the_previous_frame(datasets, tmp_path, keep_database):
    """Six castle photos processed, then the other five added: every photo registered, the first
    six where they were (< 1 % of the scene's extent), their held-out photo still held out.
    Without the previous COLMAP database all photos are reconstructed again, in the same frame."""
    from heritage_nerf.capture import process_images
    from heritage_nerf.capture.extend import add_images

    from capture_helpers import need

    photos = sorted(need(datasets / "sceaux_castle" / "images").glob("*.JPG"))
    first, more = tmp_path / "first", tmp_path / "more"
    first.mkdir()
    more.mkdir()
    for p in photos[:6]:
        shutil.copy(p, first / p.name)
    for p in photos[6:]:
        shutil.copy(p, more / p.name)
    opts = CaptureOptions(max_size=500, max_features=4096, keep_database=keep_database)
    process_images(first, tmp_path / "s1", opts)
    report = add_images(tmp_path / "s1", more, tmp_path / "s2", opts)
    d1 = json.loads((tmp_path / "s1" / "transforms.json").read_text())
    d2 = json.loads((tmp_path / "s2" / "transforms.json").read_text())
    assert len(d2["frames"]) == 11 and report.images_registered == 11
    ext = report.extra["extended"]
    assert ext["added_registered"] == 5 and ext["previous_registered_again"] == 6
    assert ext["camera_shift"]["max_of_extent"] < 0.01
    assert report.extra["registration"] == ("into the previous reconstruction" if keep_database
                                            else "all photos again (the previous COLMAP workspace was not kept)")
    before = {f["file_path"]: np.array(f["transform_matrix"]) for f in d1["frames"]}
    after = {f["file_path"]: np.array(f["transform_matrix"]) for f in d2["frames"]}
    extent = scene_extent(np.array(d1["aabb"]), np.stack([m[:3, 3] for m in before.values()]))
    for k, m in before.items():
        assert np.linalg.norm(after[k][:3, 3] - m[:3, 3]) < 0.01 * extent
    assert d2["aabb"] == d1["aabb"] and d2["hnerf_kind"] == d1["hnerf_kind"]
    assert set(d1["test_filenames"]) <= set(d2["test_filenames"])
    assert len(d2["test_filenames"]) > len(d1["test_filenames"])
