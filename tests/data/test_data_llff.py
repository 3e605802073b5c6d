"""llff.py on the shared fern (images_8 only) and on hand-made poses."""

from __future__ import annotations

import struct
import warnings

import numpy as np
import pytest
import torch
from PIL import Image

from heritage_nerf.data import SceneError, load_scene
from heritage_nerf.data.llff import choose_factor, llff_to_opengl

FOCAL = 3260.5263328805895  # fern's full-resolution focal length (poses_bounds.npy)


def read_points3d_bin(path) -> torch.Tensor:
    """xyz of a COLMAP ``points3D.bin`` (id, xyz, rgb, error, track) as ``[P, 3]`` float64."""
    pts = []
    with open(path, "rb") as f:
        (n,) = struct.unpack("<Q", f.read(8))
        for _ in range(n):
            _, x, y, z, _, _, _, _, track = struct.unpack("<QdddBBBdQ", f.read(51))
            f.seek(8 * track, 1)
            pts.append((x, y, z))
    return torch.tensor(pts, dtype=torch.float64)


@pytest.fixture(scope="module")
def fern(shared_datasets):
    return shared_datasets / "nerf_llff_data" / "fern"


def test_llff_axes_by_hand():
    # camera whose down = -y, right = +x, back = +z in world: that is an OpenGL camera at identity
    pose = torch.tensor([[[0.0, 1, 0, 1], [-1, 0, 0, 2], [0, 0, 1, 3]]])
    c2w = llff_to_opengl(pose)
    expected = torch.eye(4)
    expected[:3, 3] = torch.tensor([1.0, 2, 3])
    assert torch.equal(c2w[0], expected)


def test_choose_factor():
    assert choose_factor([1, 4, 8], 8, "x") == (8, 1)
    assert choose_factor([1, 4], 8, "x") == (4, 2)
    assert choose_factor([1, 3], 6, "x") == (3, 2)
    with pytest.warns(UserWarning, match="images_8"):
        assert choose_factor([8], 2, "x") == (8, 1)
    with pytest.raises(SceneError, match="factors"):
        choose_factor([3], 4, "x")
    with pytest.raises(SceneError, match="no 'images'"):
        choose_factor([], 4, "x")


@pytest.mark.shared_data
def test_fern_holdout_shapes_intrinsics(fern):
    train = load_scene(fern, "train", downscale=8)
    test = load_scene(fern, "test", downscale=8)
    assert test.names == ["image000", "image008", "image016"]
    assert train.num_images == 17 and "image001" in train.names and "image008" not in train.names
    assert train.images.shape == (17, 378, 504, 3) and train.kind == "forward" and train.background is None
    assert torch.allclose(train.intrinsics[0], torch.tensor([FOCAL / 8, FOCAL / 8, 252.0, 189.0]))
    assert train.meta["format"] == "llff" and train.meta["original_size"] == [3024, 4032]
    assert train.meta["images_folder"] == "images_8" and torch.equal(train.scene_box, test.scene_box)


@pytest.mark.shared_data
def test_fern_cameras_look_at_the_scene(fern):
    s = load_scene(fern, "all", downscale=8)
    pts = read_points3d_bin(fern / "sparse" / "0" / "points3D.bin")
    w2c = torch.linalg.inv(s.c2w.double())
    cam = torch.einsum("nij,pj->npi", w2c[:, :3, :3], pts) + w2c[:, None, :3, 3]
    # every SfM point is in front of every camera (OpenGL: negative camera-space z) ...
    assert bool((cam[..., 2] < 0).all())
    # ... and projects into the image for the vast majority (y up: v = cy - fy * y / -z)
    k = s.intrinsics.double()[:, None]
    u = k[..., 2] + k[..., 0] * cam[..., 0] / -cam[..., 2]
    v = k[..., 3] - k[..., 1] * cam[..., 1] / -cam[..., 2]
    inside = (u > 0) & (u < s.width) & (v > 0) & (v < s.height)
    assert float(inside.double().mean()) > 0.9
    # the frustum box holds the SfM points, and the near/far bounds bracket their depths
    box = s.scene_box.double()
    assert float(((pts >= box[0]) & (pts <= box[1])).all(-1).double().mean()) > 0.99
    # (LLFF's bounds are depth percentiles of the visible points, so compare medians)
    near_far = torch.tensor(s.meta["near_far"], dtype=torch.float64)
    median = (-cam[..., 2]).median(dim=1).values
    assert bool(((median > near_far[:, 0]) & (median < near_far[:, 1])).all())


@pytest.mark.shared_data
def test_fern_downscale_from_smaller_factor_and_fallback(fern):
    s16 = load_scene(fern, "test", downscale=16)
    assert s16.images.shape == (3, 189, 252, 3) and s16.meta["downscale"] == 16
    assert torch.allclose(s16.intrinsics[0], torch.tensor([FOCAL / 16, FOCAL / 16, 126.0, 94.5]))
    s8 = load_scene(fern, "test", downscale=8)
    assert torch.allclose(s16.images[0, 0, 0], s8.images[0, :2, :2].reshape(4, 3).mean(0))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        s1 = load_scene(fern, "test", downscale=1)
    assert len(caught) == 1 and "images_8" in str(caught[0].message)
    assert s1.meta["downscale"] == 8 and s1.meta["requested_downscale"] == 1


def test_llff_errors(tmp_path):
    (tmp_path / "images_2").mkdir()
    Image.fromarray(np.zeros((5, 6, 3), np.uint8)).save(tmp_path / "images_2" / "a.png")
    pb = np.zeros((2, 17))
    pb[:, :15] = np.array([[0, 1, 0, 0, 10], [-1, 0, 0, 0, 12], [0, 0, 1, 0, 10]], float).ravel()
    pb[:, 15:] = [1, 5]
    np.save(tmp_path / "poses_bounds.npy", pb)
    with pytest.raises(SceneError, match="1 images but .* 2 poses"):
        load_scene(tmp_path, downscale=2)
    np.save(tmp_path / "poses_bounds.npy", pb[:1])
    s = load_scene(tmp_path, "test", downscale=2)
    assert s.images.shape == (1, 5, 6, 3)
    np.save(tmp_path / "poses_bounds.npy", np.zeros((2, 15)))
    with pytest.raises(SceneError, match=r"\[N, 17\]"):
        load_scene(tmp_path, downscale=2)
