"""``hnerf train`` without ``--downscale`` / ``--preset``: the training rule of training/auto.py,
said on stderr; given values are kept."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

LEGO = Path(__file__).resolve().parents[2] / "samples" / "lego_100"


def hnerf(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "heritage_nerf.cli.main", *args], capture_output=True, text=True)


def test_train_chooses_and_says_why(tmp_path):
    r = hnerf("train", "--data", str(LEGO), "--out", str(tmp_path / "run"), "--steps", "2", "--device", "cpu")
    assert r.returncode == 0, r.stderr
    assert "preset fast: on a CPU" in r.stderr and "downscale 1:" in r.stderr
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    assert cfg["preset"] == "fast" and cfg["data"]["downscale"] == 1
    r = hnerf("train", "--data", str(LEGO), "--out", str(tmp_path / "run2"), "--steps", "2", "--preset", "tiny",
              "--downscale", "2", "--device", "cpu")
    assert r.returncode == 0, r.stderr
    assert "downscale" not in r.stderr  # both given: nothing chosen, nothing to say
    cfg = json.loads((tmp_path / "run2" / "config.json").read_text())
    assert cfg["preset"] == "tiny" and cfg["data"]["downscale"] == 2


def test_bad_input_writes_nothing(tmp_path):
    r = hnerf("train", "--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "run"))
    assert r.returncode == 2 and "error" in r.stderr and not (tmp_path / "run").exists()
    r = hnerf("train", "--data", str(LEGO), "--out", str(tmp_path / "run"), "--downscale", "0")
    assert r.returncode == 2 and "--downscale" in r.stderr and not (tmp_path / "run").exists()
