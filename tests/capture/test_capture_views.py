"""The held-out split a capture writes, and ``views.json`` (the cameras for the viewer)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from heritage_nerf.capture.options import CaptureError, CaptureOptions
from heritage_nerf.capture.views import look_target, scene_views, write_views
from heritage_nerf.capture.writer import holdout_split, make_transforms
from heritage_nerf.data import load_scene

LEGO = Path(__file__).resolve().parents[2] / "samples" / "lego_100"


def test_holdout_split_is_the_loaders_rule_written_out():
    names = [f"images/{i:02d}.png" for i in (5, 3, 11, 0, 8, 1, 2, 4, 6, 7, 9, 10)]
    train, test = holdout_split(names, 8)
    assert test == ["images/00.png", "images/08.png"]  # sorted index 0 and 8
    assert sorted(train + test) == sorted(names) and not set(train) & set(test)
    assert holdout_split(names, 0) == (sorted(names), [])
    train, test = holdout_split(names, 8, train_on_all=True)
    assert train == sorted(names) and len(test) == 2
    with pytest.raises(CaptureError, match="holdout"):
        CaptureOptions(holdout=1).validate()


def test_transforms_lists_are_what_the_loader_splits_on(tmp_path):
    scene = tmp_path / "scene"
    (scene / "images").mkdir(parents=True)
    src = json.loads((LEGO / "transforms_train.json").read_text())
    frames, cameras = [], []
    for i, fr in enumerate(src["frames"][:12]):
        name = f"images/v{i:02d}.png"
        shutil.copy(LEGO / (fr["file_path"] + ".png"), scene / name)
        frames.append({"file_path": name, "transform_matrix": fr["transform_matrix"]})
        f = 0.5 * 100 / np.tan(0.5 * src["camera_angle_x"])
        cameras.append({"camera_model": "PINHOLE", "fl_x": f, "fl_y": f, "cx": 50.0, "cy": 50.0, "w": 100, "h": 100,
                        "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0})
    split = holdout_split([f["file_path"] for f in frames], 8)
    t = make_transforms(frames, cameras, "object", np.array([[-1.5] * 3, [1.5] * 3]), {}, "images", split=split)
    (scene / "transforms.json").write_text(json.dumps(t))
    assert load_scene(scene, "test").names == ["v00", "v08"]
    assert load_scene(scene, "train").num_images == 10
    v = scene_views(scene)
    assert [x["split"] for x in v["views"]].count("test") == 2 and v["views"][0]["split"] == "train"
    assert v["views"][0]["file"] == "images/v01.png"
    assert np.linalg.norm(v["target"]) < 0.5  # lego's cameras look at the origin


def test_look_target_is_where_the_cameras_look():
    rng = np.random.default_rng(0)
    target = np.array([0.3, -0.2, 0.5])
    c2w = []
    for _ in range(8):
        eye = target + rng.normal(size=3) * 2 + np.array([0, 0, 3.0])
        z = (eye - target) / np.linalg.norm(eye - target)  # OpenGL: the camera looks along -z
        x = np.cross([0, 0, 1.0], z)
        x /= np.linalg.norm(x)
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, np.cross(z, x), z, eye
        c2w.append(m)
    assert np.allclose(look_target(np.stack(c2w)), target, atol=1e-2)
    pts = rng.normal(size=(500, 3)) * 0.1 + np.array([1.0, 2.0, 3.0])
    assert np.allclose(look_target(np.stack(c2w), pts), [1, 2, 3], atol=0.05)


def test_views_json_of_the_lego_sample(tmp_path):
    path = write_views(tmp_path, LEGO, 1)
    v = json.loads(path.read_text())
    assert v["format"] == "heritage-nerf-views" and v["version"] == 1 and v["kind"] == "object"
    train = [x for x in v["views"] if x["split"] == "train"]
    scene = load_scene(LEGO, "train")
    assert len(train) == scene.num_images
    first = np.asarray(train[0]["c2w"]).reshape(4, 4).T  # column-major
    assert np.allclose(first, scene.c2w[0].numpy(), atol=1e-5)
    fy = float(scene.intrinsics[0, 1])
    assert train[0]["fovY"] == pytest.approx(np.degrees(2 * np.arctan(50 / fy)), abs=1e-3)
    assert (train[0]["width"], train[0]["height"]) == (100, 100)
