"""``hnerf compare``: through ``main([...])`` and as the installed console script."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from heritage_nerf.cli.compare import load_rgb
from heritage_nerf.cli.main import main


def write_png(path: Path, arr: np.ndarray, mode: str | None = None) -> Path:
    Image.fromarray(arr, mode=mode).save(path)
    return path


@pytest.mark.shared_data
def test_json_output_on_examples(lpips_weights_file, lpips_examples, capsys):
    rc = main(["compare", str(lpips_examples["ref"]), str(lpips_examples["p1"]), "--json"])
    assert rc == 0
    out = capsys.readouterr().out
    m = json.loads(out)  # exactly one JSON object
    assert set(m) == {"psnr", "ssim", "lpips"}
    assert m["lpips"] == pytest.approx(0.138, abs=0.002)
    assert 0 < m["ssim"] < 1 and m["psnr"] > 0


@pytest.mark.shared_data
def test_table_output(lpips_weights_file, lpips_examples, capsys):
    assert main(["compare", str(lpips_examples["ref"]), str(lpips_examples["p0"])]) == 0
    out = capsys.readouterr().out
    for name in ("PSNR", "SSIM", "LPIPS"):
        assert name in out
    assert "0.72" in out


def test_identical_images_json_has_null_psnr(lpips_weights_file, tmp_path, capsys):
    img = (np.random.default_rng(0).uniform(size=(40, 40, 3)) * 255).astype(np.uint8)
    a = write_png(tmp_path / "a.png", img)
    assert main(["compare", str(a), str(a), "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m == {"psnr": None, "ssim": pytest.approx(1.0), "lpips": 0.0}


def test_alpha_is_composited_on_white(tmp_path):
    rgba = np.zeros((4, 5, 4), np.uint8)
    rgba[..., 0] = 255  # red, ...
    rgba[0, :, 3] = 255  # ... opaque in the first row only
    rgba[1, :, 3] = 128
    img = load_rgb(write_png(tmp_path / "rgba.png", rgba, "RGBA"))
    assert img.shape == (4, 5, 3) and img.dtype == torch.float32
    assert torch.allclose(img[0], torch.tensor([1.0, 0.0, 0.0]))
    assert torch.allclose(img[2:], torch.ones(2, 5, 3))  # transparent -> white
    half = 128 / 255
    assert torch.allclose(img[1], torch.tensor([1.0, 1 - half, 1 - half]))


def test_16bit_grey_keeps_its_range(tmp_path):
    grey = np.full((6, 6), 65535 // 2, np.uint16)
    img = load_rgb(write_png(tmp_path / "g16.png", grey))
    assert torch.allclose(img, torch.full((6, 6, 3), (65535 // 2) / 65535))


def test_size_mismatch_is_usage_error(tmp_path, capsys):
    a = write_png(tmp_path / "a.png", np.zeros((32, 40, 3), np.uint8))
    b = write_png(tmp_path / "b.png", np.zeros((40, 32, 3), np.uint8))
    assert main(["compare", str(a), str(b)]) == 2
    err = capsys.readouterr().err
    assert "differ in size" in err and "40x32" in err and err.count("\n") == 1


def test_missing_and_unreadable_files(tmp_path, capsys):
    good = write_png(tmp_path / "a.png", np.zeros((32, 32, 3), np.uint8))
    assert main(["compare", str(good), str(tmp_path / "nope.png")]) == 2
    assert "no such image file" in capsys.readouterr().err
    junk = tmp_path / "junk.png"
    junk.write_text("not an image")
    assert main(["compare", str(junk), str(good)]) == 2
    assert "cannot read image" in capsys.readouterr().err


def test_missing_weights_is_usage_error(tmp_path, monkeypatch, capsys):
    import heritage_nerf.eval.lpips as lpips_mod

    monkeypatch.setenv("HNERF_CACHE", str(tmp_path / "empty"))
    monkeypatch.setattr(lpips_mod, "_shared", {})
    a = write_png(tmp_path / "a.png", np.zeros((32, 32, 3), np.uint8))
    assert main(["compare", str(a), str(a)]) == 2
    assert "lpips_weights fetch" in capsys.readouterr().err


def test_too_small_for_metrics_is_usage_error(tmp_path, capsys, fake_weight_arrays, monkeypatch):
    import heritage_nerf.eval.lpips as lpips_mod

    # A stand-in model so this runs without the real weights; the size check fires first anyway.
    monkeypatch.setattr(lpips_mod, "_shared", {"cpu": lpips_mod.LPIPS(fake_weight_arrays)})
    a = write_png(tmp_path / "a.png", np.zeros((20, 20, 3), np.uint8))
    assert main(["compare", str(a), str(a)]) == 2
    assert "at least 31x31" in capsys.readouterr().err


@pytest.mark.shared_data
def test_console_script(lpips_weights_file, lpips_examples):
    exe = Path(sys.executable).with_name("hnerf")
    if not exe.is_file():
        pytest.skip(f"console script not installed at {exe} (pip install -e .)")
    proc = subprocess.run([str(exe), "compare", str(lpips_examples["ref"]),
                           str(lpips_examples["p0"]), "--json"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    m = json.loads(proc.stdout)
    assert m["lpips"] == pytest.approx(0.722, abs=0.002)
    # (Exit code 2 on bad input is checked through main() above; one process start is enough.)
