"""End to end: ``hnerf train / eval / render`` on the bundled real sample (no ../shared needed)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from heritage_nerf.cli.main import main
from heritage_nerf.data import load_scene
from heritage_nerf.eval.metrics import psnr

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "samples" / "lego_100"
HNERF = [sys.executable, "-m", "heritage_nerf.cli.main"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """One tiny training run at 50x50, shared by the tests of this module."""
    out = tmp_path_factory.mktemp("runs") / "tiny"
    rc = main(["train", "--data", str(SAMPLE), "--out", str(out), "--preset", "tiny", "--downscale", "2"])
    assert rc == 0
    return out


def test_run_directory_layout(tiny_run):
    cfg = json.loads((tiny_run / "config.json").read_text())
    assert cfg["preset"] == "tiny" and cfg["data"]["downscale"] == 2
    assert (tiny_run / "checkpoint" / "state.pt").is_file()
    meta = json.loads((tiny_run / "checkpoint" / "meta.json").read_text())
    assert meta["finished"] and meta["step"] == cfg["train"]["steps"]
    lines = [json.loads(x) for x in (tiny_run / "metrics.jsonl").read_text().splitlines()]
    progress = [x for x in lines if x["event"] == "progress"]
    assert progress and progress[-1]["step"] == meta["step"]
    assert {x["stage"] for x in lines if x["event"] == "stagechanged"} >= {1, 2, 3}


def test_tiny_model_learns_the_scene(tiny_run, capsys):
    """Test-view PSNR must clearly beat the best constant image (the training mean colour)."""
    assert main(["eval", "--run", str(tiny_run), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    train = load_scene(SAMPLE, "train", 2)
    test = load_scene(SAMPLE, "test", 2)
    mean = train.images.mean(dim=(0, 1, 2))
    baseline = float(np.mean([psnr(mean.expand_as(im), im) for im in test.images]))
    assert res["continuous"]["psnr"] > baseline + 4, (res, baseline)
    assert res["binary"]["psnr"] > baseline + 4, (res, baseline)
    assert 0 < res["binary"]["ssim"] <= 1 and 0 <= res["binary"]["lpips"] < 1
    assert res["train_seconds"] > 0 and res["steps"] > 0


def test_render_writes_one_png_per_view(tiny_run, tmp_path):
    out = tmp_path / "png"
    assert main(["render", "--run", str(tiny_run), "--out", str(out)]) == 0
    names = sorted(p.name for p in out.glob("*.png"))
    test = load_scene(SAMPLE, "test", 2)
    assert names == sorted(f"{n}.png" for n in test.names)
    im = np.asarray(Image.open(out / "r_0.png"))
    assert im.shape == (50, 50, 3)
    assert main(["render", "--run", str(tiny_run), "--out", str(tmp_path / "d"), "--output", "depth"]) == 0
    d = np.asarray(Image.open(tmp_path / "d" / "r_0.png"))
    assert d.dtype == np.uint16 or d.dtype == np.int32
    assert d.max() > 0


@pytest.mark.parametrize("argv, message", [
    (["--data", "/nonexistent/scene"], "does not exist"),
    (["--data", "{empty}"], "expected"),
    (["--data", str(SAMPLE), "--preset", "nope"], "unknown preset"),
])
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, argv, message):
    (tmp_path / "empty").mkdir()
    argv = [a.replace("{empty}", str(tmp_path / "empty")) for a in argv]
    out = tmp_path / "run"
    res = subprocess.run([*HNERF, "train", *argv, "--out", str(out)], capture_output=True, text=True)
    assert res.returncode == 2
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and message in err[0], res.stderr
    assert not out.exists()


def test_existing_run_needs_resume(tiny_run, capsys):
    assert main(["train", "--data", str(SAMPLE), "--out", str(tiny_run)]) == 2
    assert "--resume" in capsys.readouterr().err


def test_ctrl_c_saves_and_resume_finishes(tmp_path):
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([*HNERF, "train", "--data", str(SAMPLE), "--out", str(out), "--preset", "tiny",
                             "--downscale", "2", "--steps", "100000"], stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.time() + 120
    while time.time() < deadline and not (out / "metrics.jsonl").exists():
        time.sleep(0.5)
    time.sleep(3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "--resume" in err
    meta = json.loads((out / "checkpoint" / "meta.json").read_text())
    assert 0 < meta["step"] < 100000 and not meta["finished"]
    state = torch.load(out / "checkpoint" / "state.pt", weights_only=False)
    assert state["step"] == meta["step"]
    # resume with a smaller budget is not allowed to change the config; it continues the same run
    cfg = json.loads((out / "config.json").read_text())
    cfg["train"]["steps"] = meta["step"] + 20
    (out / "config.json").write_text(json.dumps(cfg))
    assert main(["train", "--data", str(SAMPLE), "--out", str(out), "--resume"]) == 0
    meta2 = json.loads((out / "checkpoint" / "meta.json").read_text())
    assert meta2["finished"] and meta2["step"] == meta["step"] + 20
