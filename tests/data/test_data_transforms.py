"""transforms.py on the shared instant-ngp fox and on synthetic ring captures."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
import torch
from PIL import Image

from heritage_nerf.data import SceneError, load_scene
from heritage_nerf.data.transforms import closest_point_to_axes, estimate_box, load_transforms


def _load(path, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = load_scene(path, **kw)
    return scene, [str(w.message) for w in caught]


@pytest.fixture(scope="module")
def fox(shared_datasets):
    return shared_datasets / "instant_ngp_fox" / "fox"


@pytest.fixture(scope="module")
def fox_all(fox):
    """All 50 present fox images at downscale 8, and the warnings raised while loading."""
    return _load(fox, split="all", downscale=8)


@pytest.mark.shared_data
def test_fox_skips_missing_frames_with_one_warning_and_splits(fox, fox_all):
    everything, msgs = fox_all
    assert everything.num_images == 50
    assert len(msgs) == 1 and "skipped 17 of 67" in msgs[0]
    test, _ = _load(fox, split="test", downscale=8)
    assert test.num_images == 7 and test.names == everything.names[::8]
    assert test.names[:3] == ["0001", "0012", "0027"]
    assert everything.names == sorted(everything.names)
    assert torch.equal(everything.scene_box, test.scene_box)
    assert torch.equal(test.images, everything.images[::8])
    assert test.meta["skipped_missing"] == 17 and test.meta["format"] == "transforms"


@pytest.mark.shared_data
def test_fox_intrinsics_distortion_box(fox_all, geom):
    s, _ = fox_all
    assert s.images.shape == (50, 240, 135, 3)
    assert s.meta["original_size"] == [1920, 1080]
    k = torch.tensor([1375.52, 1374.49, 554.558, 965.268]) / 8
    assert torch.allclose(s.intrinsics, k.expand(50, 4))
    assert torch.allclose(s.distortion[0], torch.tensor([0.0578421, -0.0805099, -0.000980296, 0.00015575]))
    assert s.background is None and s.masks is None and s.kind == "object"
    centre, half = s.cube()
    assert s.meta["scene_box_rule"].startswith("object")
    # every camera looks at the estimated centre (COLMAP's fox sits near the origin) ...
    assert float(view_angles_deg := geom.view_angles_deg(s.c2w, centre).max()) < 20.0, view_angles_deg
    assert float(centre.norm()) < 0.2
    # ... from outside the box (grown 1.3x: an object in its surroundings), and the box is a
    # sensible fraction of the camera distance
    assert s.meta["scene_box_rule"].endswith("grown x1.30")
    outside = (s.c2w[:, :3, 3] - centre).abs().max(-1).values
    assert float(outside.min()) > 1.1 * half
    assert 1.0 < half < 3.0


def test_box_rule_on_a_ring(ring_scene):
    centre = torch.tensor([0.5, -0.2, 0.3])
    s, msgs = _load(ring_scene(centre=tuple(centre.tolist())).parent, split="all")
    assert msgs == [] and s.num_images == 9
    got_c, half = s.cube()
    assert torch.allclose(got_c, centre, atol=1e-5)
    # photos without alpha: an object in its surroundings, the cube grown 1.3x (the nearest camera, at
    # 4 cos 40 deg = 3.06 (L-inf), caps it at 0.88 * 3.06 = 2.70, above 1.3 * 1.10)
    # half = 1.3 * distance * sin(narrower half fov) = 1.3 * 4 * sqrt(1.09) * sin(atan(3 / 11))
    assert abs(half - 1.3 * 4 * math.sqrt(1.09) * math.sin(math.atan(3 / 11))) < 1e-4
    assert s.meta["scene_box_rule"].endswith("grown x1.30")
    # with alpha (a masked object: a known background), the plain rule
    _, half = load_scene(ring_scene(mode="RGBA", centre=tuple(centre.tolist())), split="all").cube()
    assert abs(half - 4 * math.sqrt(1.09) * math.sin(math.atan(3 / 11))) < 1e-4
    c, cond = closest_point_to_axes(torch.tensor([[0.0, 0, 0], [0, 2, 0]]), torch.tensor([[1.0, 0, 0], [1, 0, 0]]))
    assert cond < 1e-9  # parallel axes are detected


def test_grown_cube_keeps_every_camera_outside(geom):
    # six cameras 3 away on the axes, looking at the origin
    eyes = [(3, 0, 0), (-3, 0, 0), (0, 3, 0), (0, -3, 0), (0, 0, 3), (0, 0, -3)]
    c2w = torch.tensor(np.stack([geom.look_at(e, (0, 0, 0), (0, 1, 0) if e[1] == 0 else (1, 0, 0)) for e in eyes]),
                       dtype=torch.float32)
    for sin_fov, plain, grown in ((0.5, 1.5, 1.95), (0.8, 2.4, 2.64), (0.95, 2.85, 2.85)):
        half_fov = torch.full((6,), math.asin(sin_fov))
        box, _ = estimate_box(c2w, half_fov, "object")
        assert abs(float(box[1, 0]) - plain) < 1e-4  # 3 sin(fov)
        box, _ = estimate_box(c2w, half_fov, "object", surroundings=True)
        # max(plain, min(1.3 plain, 0.88 * 3)): grown 1.3x; capped at 2.64; never below the plain cube
        assert abs(float(box[1, 0]) - grown) < 1e-4 and torch.allclose(box.sum(0), torch.zeros(3), atol=1e-5)


def test_holdout_split_is_sorted_every_8th(ring_scene):
    path = ring_scene(n=17)
    test, _ = _load(path, split="test")
    train, _ = _load(path, split="train")
    assert test.names == ["f00", "f08", "f16"] and len(train.names) == 14
    assert _load(path, split="val")[0].names == test.names


def test_explicit_box_kind_and_split_lists(ring_scene):
    path = ring_scene(extra_top={
        "aabb": [[-1, -2, -3], [1, 2, 3]], "hnerf_kind": "room",
        "train_filenames": ["imgs/f01.png", "imgs/f02.png"], "test_filenames": ["./imgs/f05.png"],
    })
    s, msgs = _load(path)
    assert msgs == [] and s.kind == "room" and s.names == ["f01", "f02"]
    assert torch.equal(s.scene_box, torch.tensor([[-1.0, -2, -3], [1, 2, 3]]))
    assert _load(path, split="test")[0].names == ["f05"]
    data = json.loads(path.read_text())
    data["hnerf_kind"] = "sphere"
    path.write_text(json.dumps(data))
    with pytest.raises(SceneError, match="hnerf_kind"):
        load_scene(path)


def test_forward_kind_without_box_warns(ring_scene):
    _, msgs = _load(ring_scene(extra_top={"hnerf_kind": "forward"}))
    assert len(msgs) == 1 and "aabb" in msgs[0]


def test_intrinsics_overrides_angle_and_rescale(ring_scene):
    # per-frame override as nerfstudio allows
    s, _ = _load(ring_scene(per_frame=lambda i, root: {"fl_x": 20.0 + i} if i == 1 else {}), split="all")
    assert s.intrinsics[1, 0] == 21.0 and s.intrinsics[0, 0] == 10.0 and s.intrinsics[1, 1] == 11.0
    # camera_angle_x only: fx = fy = 0.5 * 8 / tan(0.5 * angle); centre defaults to the image centre
    path = ring_scene()
    data = json.loads(path.read_text())
    for key in ("fl_x", "fl_y", "cx", "cy"):
        del data[key]
    data["camera_angle_x"] = 2 * math.atan(0.5)
    path.write_text(json.dumps(data))
    s = load_scene(path, split="all", downscale=2)
    assert torch.allclose(s.intrinsics[0], torch.tensor([4.0, 4.0, 2.0, 1.5]))
    # json calibrated at 16x12 but files are 8x6: intrinsics follow the files
    data.update(w=16, h=12, fl_x=10.0, cx=8.0, cy=6.0)
    path.write_text(json.dumps(data))
    s = load_scene(path, split="all")
    assert torch.allclose(s.intrinsics[0], torch.tensor([5.0, 5.0, 4.0, 3.0]))
    assert s.meta["intrinsics_rescaled"] == [0.5, 0.5]


def _depth_and_mask(i, root):
    mm = np.full((6, 8), 1000 * (i + 1), np.uint16)
    mm[0, 0] = 0
    Image.fromarray(mm).save(root / f"d{i}.png")
    Image.fromarray(np.full((6, 8), 255 if i else 0, np.uint8)).save(root / f"m{i}.png")
    out = {"mask_path": f"m{i}.png"}
    if i != 2:
        out["depth_file_path"] = f"d{i}.png"
    return out


def test_depth_and_masks(ring_scene):
    path = ring_scene(per_frame=_depth_and_mask, extra_top={"depth_scale": 0.5})
    s = load_scene(path, split="all", downscale=2)
    assert s.depths.shape == (9, 3, 4) and s.masks.shape == (9, 3, 4)
    # frame f01 (index 1 in sorted order): 2000 mm * 1e-3 * 0.5 world units per metre = 1.0
    # and the block holding the invalid pixel averages the three valid ones only
    assert torch.allclose(s.depths[1], torch.ones(3, 4))
    assert torch.equal(s.depths[2], torch.zeros(3, 4))  # no depth file -> invalid
    assert torch.equal(s.masks[0], torch.zeros(3, 4)) and torch.equal(s.masks[1], torch.ones(3, 4))
    data = json.loads(path.read_text())
    data["depth_unit_scale_factor"] = 1e-4
    for j, fr in enumerate(data["frames"]):
        np.save(path.parent / f"d{j}.npy", np.full((6, 8), 3.0, np.float32))
        fr["depth_file_path"] = f"d{j}.npy"
    path.write_text(json.dumps(data))
    s = load_scene(path, split="all")
    assert torch.allclose(s.depths, torch.full((9, 6, 8), 1.5))  # .npy is metres; * depth_scale


def test_rgba_images_give_white_background_and_masks(ring_scene):
    s = load_scene(ring_scene(mode="RGBA"), split="all")
    assert torch.equal(s.background, torch.ones(3)) and s.masks.shape == (9, 6, 8)


def test_transforms_errors(ring_scene):
    path = ring_scene()
    data = json.loads(path.read_text())
    bad = dict(data, camera_model="OPENCV_FISHEYE")
    path.write_text(json.dumps(bad))
    with pytest.raises(SceneError, match="OPENCV_FISHEYE"):
        load_scene(path)
    bad = {k: v for k, v in data.items() if k not in ("fl_x", "fl_y")}
    path.write_text(json.dumps(bad))
    with pytest.raises(SceneError, match="focal"):
        load_scene(path)
    for p in (path.parent / "imgs").iterdir():
        p.unlink()
    path.write_text(json.dumps(data))
    with pytest.raises(SceneError, match="none of the 9 listed image files exist"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        load_transforms(path)
    path.write_text("{not json")
    with pytest.raises(SceneError, match="cannot parse"):
        load_scene(path)


def test_depth_of_the_wrong_size_names_the_file(ring_scene):
    def small_depth(i, root):
        Image.fromarray(np.ones((3, 4), np.uint16)).save(root / f"d{i}.png")
        return {"depth_file_path": f"d{i}.png"}

    with pytest.raises(SceneError, match=r"d0\.png is \(3, 4\).*image is \(6, 8\)"):
        load_scene(ring_scene(per_frame=small_depth), split="all")
