"""A scene written by ``hnerf process`` trains with ``hnerf train`` as it is (no hand edit)."""

from __future__ import annotations

import json
import math
import shutil

import pytest

from heritage_nerf.cli.main import main


@pytest.mark.shared_data
def test_photos_to_scene_to_trained_run(shared_datasets, tmp_path, capsys):
    src = shared_datasets / "vggsfm_examples" / "statue" / "images"
    scene = tmp_path / "statue"
    assert main(["process", "--images", str(src), "--out", str(scene), "--max-size", "320",
                 "--max-features", "2048", "--quiet"]) == 0
    run = tmp_path / "run"
    assert main(["train", "--data", str(scene), "--out", str(run), "--preset", "tiny", "--steps", "40"]) == 0
    capsys.readouterr()
    assert main(["eval", "--run", str(run), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["views"] >= 1 and math.isfinite(res["binary"]["psnr"])


@pytest.mark.shared_data
def test_rgbd_scene_trains_with_depth_and_eval_reports_depth_error(shared_datasets, tmp_path, capsys):
    src = shared_datasets / "7scenes_redkitchen_tsdf_fusion" / "data"
    if not src.is_dir():
        pytest.skip(f"{src} missing")
    scene = tmp_path / "kitchen"
    assert main(["process", "--rgbd", str(src), "--out", str(scene), "--frames", "16", "--quiet"]) == 0
    run = tmp_path / "run"
    assert main(["train", "--data", str(scene), "--out", str(run), "--preset", "tiny", "--steps", "60",
                 "--downscale", "8"]) == 0
    logged = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    depth_terms = [x["extra"]["depth_rmse"] for x in logged if x["event"] == "progress" and "depth_rmse" in x["extra"]]
    assert depth_terms and all(math.isfinite(v) for v in depth_terms)  # the depth loss was active
    capsys.readouterr()
    assert main(["eval", "--run", str(run), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    for model in ("continuous", "binary"):
        assert "depth_rmse" in res[model] and res[model]["depth_rmse"] >= 0
    shutil.rmtree(scene)
