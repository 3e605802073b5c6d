"""blender.py on the shared lego (downscaled) and on a tiny synthetic scene."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from PIL import Image

from heritage_nerf.data import SceneError, load_scene


@pytest.mark.shared_data
def test_lego_splits_counts_shapes_intrinsics(lego8, geom):
    train = lego8("train")
    assert train.images.shape == (100, 100, 100, 3) and train.images.dtype == torch.float32
    assert train.masks.shape == (100, 100, 100)
    assert train.names[:3] == ["r_0", "r_1", "r_2"]
    fx = 50.0 / math.tan(0.5 * 0.6911112070083618)
    assert abs(fx - 138.8889) < 1e-3
    assert torch.allclose(train.intrinsics, torch.tensor([fx, fx, 50.0, 50.0]).expand(100, 4))
    assert torch.equal(train.background, torch.ones(3))
    assert train.kind == "object" and torch.equal(train.scene_box, torch.tensor([[-1.2] * 3, [1.2] * 3]))
    assert train.meta["format"] == "blender" and train.meta["original_size"] == [800, 800]
    assert train.meta["downscale"] == 8
    # images are composited over white: corners are background, alpha there is 0
    assert torch.allclose(train.images[:, 0, 0], torch.ones(100, 3)) and float(train.masks[:, 0, 0].max()) == 0.0
    # every camera looks at the origin (the lego) within a few degrees
    assert float(geom.view_angles_deg(train.c2w, torch.zeros(3)).max()) < 3.0
    assert torch.allclose(train.c2w[:, 3], torch.tensor([0.0, 0.0, 0.0, 1.0]).expand(100, 4))


@pytest.mark.shared_data
def test_lego_test_split_ignores_depth_renders(lego8):
    test = lego8("test")
    assert test.images.shape == (25, 100, 100, 3)
    assert test.names[:3] == ["r_0", "r_8", "r_16"]
    assert not any("depth" in n for n in test.names)
    assert lego8("val").num_images == 10
    assert torch.equal(test.scene_box, lego8("train").scene_box)


def _tiny_blender(root, alpha, geom):
    (root / "train").mkdir(parents=True)
    arr = np.zeros((4, 4, 4), np.uint8)
    arr[..., 2] = 255
    arr[..., 3] = alpha
    Image.fromarray(arr, "RGBA").save(root / "train" / "a.png")
    c2w = geom.look_at((0.0, -4.0, 0.0)).tolist()
    (root / "transforms_train.json").write_text(
        json.dumps({"camera_angle_x": math.pi / 2, "frames": [{"file_path": "./train/a", "transform_matrix": c2w}]})
    )


def test_tiny_blender_intrinsics_and_compositing(tmp_path, geom):
    alpha = np.array([[255, 0, 0, 0]] * 4, np.uint8)
    _tiny_blender(tmp_path, alpha, geom)
    s = load_scene(tmp_path, "train", downscale=2)
    # fx = 0.5 * 4 / tan(45 deg) = 2 at full size -> 1 at half size
    assert torch.allclose(s.intrinsics, torch.tensor([[1.0, 1.0, 1.0, 1.0]]))
    # left 2x2 block: two opaque blue + two transparent over white -> (0.5, 0.5, 1), alpha 0.5
    assert torch.allclose(s.images[0, 0, 0], torch.tensor([0.5, 0.5, 1.0]))
    assert torch.allclose(s.masks[0], torch.tensor([[0.5, 0.0], [0.5, 0.0]]))


def test_blender_errors(tmp_path, geom):
    _tiny_blender(tmp_path, 255, geom)
    with pytest.raises(SceneError, match="splits train, val, test"):
        load_scene(tmp_path, "all")
    with pytest.raises(SceneError, match="transforms_test.json"):
        load_scene(tmp_path, "test")
    (tmp_path / "train" / "a.png").unlink()
    with pytest.raises(SceneError, match=r"frame 0: image .*train/a\(\.png\) not found"):
        load_scene(tmp_path)
