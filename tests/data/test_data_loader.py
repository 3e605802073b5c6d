"""loader.py: format detection, dispatch, error messages for wrong paths."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from heritage_nerf.data import Scene, SceneError, detect_format, load_scene

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "lego_100"


@pytest.mark.shared_data
def test_detect_format_on_shared_data(shared_datasets):
    assert detect_format(shared_datasets / "nerf_synthetic" / "lego") == "blender"
    assert detect_format(shared_datasets / "instant_ngp_fox" / "fox") == "transforms"
    assert detect_format(shared_datasets / "instant_ngp_fox" / "fox" / "transforms.json") == "transforms"
    assert detect_format(shared_datasets / "nerf_llff_data" / "fern") == "llff"
    with pytest.raises(SceneError, match="no scene found .*transforms_train.json.*transforms.json.*poses_bounds"):
        detect_format(shared_datasets / "sceaux_castle")


def test_detect_format_sample_and_marker_files():
    assert detect_format(SAMPLE) == "blender"
    assert detect_format(SAMPLE / "transforms_train.json") == "blender"
    with pytest.raises(SceneError, match="not a scene file"):
        detect_format(SAMPLE / "SOURCE.md")


def test_missing_and_empty_paths(tmp_path):
    with pytest.raises(SceneError, match="does not exist.*expected a directory with one of"):
        load_scene(tmp_path / "nowhere")
    with pytest.raises(SceneError, match="no scene found in .*expected one of"):
        load_scene(tmp_path)
    (tmp_path / "transforms.json").write_text(json.dumps({"fl_x": 1.0, "frames": []}))
    with pytest.raises(SceneError, match="lists no frames"):
        load_scene(tmp_path)


def test_llff_without_images_says_so(tmp_path):
    np.save(tmp_path / "poses_bounds.npy", np.zeros((3, 17)))
    with pytest.raises(SceneError, match="no 'images' or 'images_N' folder"):
        load_scene(tmp_path)


def test_bad_arguments():
    with pytest.raises(SceneError, match="downscale"):
        load_scene(SAMPLE, downscale=0)
    with pytest.raises(SceneError, match="downscale"):
        load_scene(SAMPLE, downscale=1.5)
    with pytest.raises(SceneError, match="split"):
        load_scene(SAMPLE, split="training")


def test_meta_records_provenance():
    s = load_scene(SAMPLE, "val", downscale=2)
    assert isinstance(s, Scene) and s.images.shape == (10, 50, 50, 3)
    assert s.meta["format"] == "blender" and s.meta["downscale"] == 2 and s.meta["original_size"] == [100, 100]
    json.dumps(s.meta)  # JSON-able
