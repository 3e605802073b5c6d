"""End to end: a tiny trained run is baked; the files parse back with the counts the manifest
states; the reference render of the asset matches the binary model's render; bad runs and bad
outputs give one clear error and leave nothing behind; the CLI entry points work.

The run (``tiny`` preset, 200 steps on lego_100 at 50 x 50 px, about a minute) and its asset are
made once per session.
"""

from __future__ import annotations

import argparse
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from heritage_nerf.bake import BakeError, bake_run
from heritage_nerf.bake.obj import obj_bytes
from heritage_nerf.bake.visibility import candidate_mask, search_grid
from heritage_nerf.render.asset import page_quads

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "samples" / "lego_100"
DOWNSCALE = 2


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory) -> Path:
    from heritage_nerf.training import train

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        out = tmp_path_factory.mktemp("bake") / "run"
        train(SAMPLE, out, preset="tiny", steps=200, downscale=DOWNSCALE, device="cpu", sink=None,
              overrides={"max_rays": 1024, "hits_per_step": 8192})
    finally:
        torch.set_num_threads(before)
    return out


@pytest.fixture(scope="session")
def tiny_asset(tiny_run, tmp_path_factory):
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        out = tmp_path_factory.mktemp("asset") / "lego"
        report = bake_run(tiny_run, out, extra_views=32, device="cpu")
    finally:
        torch.set_num_threads(before)
    return out, report


def _manifest(asset: Path) -> dict:
    return json.loads((asset / "manifest.json").read_text())


def test_files_parse_back_with_the_stated_counts(tiny_asset):
    trimesh = pytest.importorskip("trimesh")
    asset, report = tiny_asset
    man = _manifest(asset)
    assert man["format"] == "heritage-nerf-asset" and man["version"] == 2
    assert sorted(p.name for p in asset.iterdir()) == sorted(
        ["manifest.json", "mlp.json"] + [p[k] for p in man["pages"] for k in ("mesh", "feat0", "feat1")]
        + man["evidence"]["pages"])
    kept = man["counts"]["kept"]
    assert kept > 0 and sum(p["quads"] for p in man["pages"]) == kept
    occupied = 0
    for i, p in enumerate(man["pages"]):
        assert p["mesh"] == f"shape{i}.mesh.bin" and p["feat0"] == f"shape{i}.pngfeat0.png"
        data = (asset / p["mesh"]).read_bytes()
        assert len(data) == 12 * p["vertices"] + 16 * p["quads"]
        v = np.frombuffer(data, "<f4", count=3 * p["vertices"]).reshape(-1, 3)
        assert len(v) <= 4 * p["quads"] and len(np.unique(v, axis=0)) == len(v)  # shared corners once
        corners, uvs = page_quads(p, man["patch"], data)
        assert corners.shape == (p["quads"], 4, 3) and uvs.shape == (p["quads"], 4, 2)
        assert (uvs >= 0).all() and (uvs <= 1).all()
        lo, hi = np.array(man["scene_box"])
        assert (corners >= lo - 1e-4).all() and (corners <= hi + 1e-4).all()
        # the same quads through a third-party loader, from the OBJ the MobileNeRF export writes
        mesh = trimesh.load(io.BytesIO(obj_bytes(corners, uvs)), file_type="obj", process=False)
        assert mesh.vertices.shape == (4 * p["quads"], 3) and mesh.faces.shape == (2 * p["quads"], 3)
        for k in ("feat0", "feat1"):
            with Image.open(asset / p[k]) as im:
                assert im.mode == "RGBA" and im.size == (p["width"], p["height"])
        f0 = np.asarray(Image.open(asset / p["feat0"]))
        f1 = np.asarray(Image.open(asset / p["feat1"]))
        empty = f0[..., 0] == 0
        assert (f0[empty] == 0).all() and (f1[empty] == 0).all()
        occupied += int((~empty).sum())
    assert occupied == man["counts"]["occupied_texels"]
    mlp = json.loads((asset / "mlp.json").read_text())
    assert mlp["obj_num"] == len(man["pages"])
    widths = [len(mlp["0_weights"])] + [len(mlp[f"{i}_bias"]) for i in range(len(man["mlp"]["layers"]) - 1)]
    assert widths == man["mlp"]["layers"] == [11, 16, 16, 3]
    assert man["bytes"] == {k: v for k, v in report.bytes.items() if k != "manifest.json"}
    assert report.total_mb == pytest.approx(sum(f.stat().st_size for f in asset.iterdir()) / 1e6)


def test_counts_are_consistent(tiny_run, tiny_asset):
    from heritage_nerf.training import load_model

    asset, _ = tiny_asset
    c = _manifest(asset)["counts"]
    assert 0 < c["kept"] <= c["first_opaque"] <= c["hit"] <= c["candidates"]
    assert c["kept"] == c["first_opaque"] - c["pruned_unseen"] - c["pruned_small"]
    assert c["extra_only"] >= c["pruned_unseen"] and c["components"] >= 1 and c["min_component"] == 8
    model, *_ = load_model(tiny_run, "cpu")
    assert c["candidates"] == int(candidate_mask(search_grid(model), model.res).sum())
    P = _manifest(asset)["patch"]
    assert c["kept"] <= c["occupied_texels"] <= c["kept"] * P * P
    assert c["views"] == 100 + 32 and c["extra_views"] == 32 and c["rays_full"] == c["views"] * 50 * 50 * 4
    assert 0 < c["rays"] <= c["rays_full"] and 1 <= c["stride"]["min"] <= c["stride"]["max"]


def test_reference_render_matches_the_binary_model(tiny_run, tiny_asset):
    from heritage_nerf.data import load_scene
    from heritage_nerf.eval.metrics import psnr
    from heritage_nerf.eval.run_eval import shipped_render_options
    from heritage_nerf.models.views import render_view, scene_camera
    from heritage_nerf.render import load_asset, render_asset
    from heritage_nerf.training import load_model

    asset_dir, _ = tiny_asset
    model, info, _, _ = load_model(tiny_run, "cpu")
    assert shipped_render_options(info.config) == {"supersample": 2, "quantize": True}
    asset = load_asset(asset_dir)
    scene = load_scene(SAMPLE, "test", DOWNSCALE)
    for i in (0, 3):
        cam = scene_camera(scene, i)
        want = render_view(model, cam, scene.background, binary=True, supersample=2, quantize=True)
        got = render_asset(asset, cam)
        assert float(want["acc_binary"].mean()) > 0.05  # the model shows something
        assert psnr(got["rgb"], want["rgb_binary"]) >= 35.0
        assert (got["acc"] - want["acc_binary"]).abs().mean() < 0.01
        # the asset is read as the model was trained: bilinear texels (reading one texel is not it)
        assert model.texel_filter == asset.texel_filter == "bilinear"
        near = render_asset(asset, cam, texel_filter="nearest")
        print(f"view {i}: asset vs model {psnr(got['rgb'], want['rgb_binary']):.2f} dB, "
              f"read nearest {psnr(near['rgb'], want['rgb_binary']):.2f} dB")
        assert psnr(near["rgb"], want["rgb_binary"]) < psnr(got["rgb"], want["rgb_binary"]) - 1.0


def test_progress_and_the_full_resolution_reference(tiny_run, tiny_asset, tmp_path):
    """Every phase reports growing fractions that end at 1, in the order visibility, textures,
    write; the lattice bake keeps a subset of what tracing every sub-pixel keeps, and nearly all."""
    asset, report = tiny_asset
    calls = []
    torch.set_num_threads(1)
    full = bake_run(tiny_run, tmp_path / "full", extra_views=32, device="cpu", full_visibility=True,
                    progress=lambda p, d, n: calls.append((p, d, n)))
    phases = [p for i, (p, _, _) in enumerate(calls) if i == 0 or calls[i - 1][0] != p]
    assert phases == ["visibility", "textures", "write"]
    for ph in phases:
        fr = [d / n for p, d, n in calls if p == ph]
        assert fr == sorted(fr) and fr[-1] == 1.0 and all(0 <= f <= 1 for f in fr)
    cf, cl = full.counts, report.counts
    assert cf["rays"] == cf["rays_full"] == cl["rays_full"] and cf["stride"]["max"] == 1
    # the lattice's rays are sub-pixels of the same cameras: it finds no quad the full trace misses
    assert cl["first_opaque"] <= cf["first_opaque"] and cl["kept"] >= 0.97 * cf["kept"]


def test_run_without_checkpoint_is_refused_and_leaves_nothing(tiny_run, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(tiny_run / "config.json", run / "config.json")
    out = tmp_path / "assets" / "x"
    with pytest.raises(BakeError, match="no checkpoint"):
        bake_run(run, out)
    with pytest.raises(BakeError, match="not a training run"):
        bake_run(tmp_path / "nowhere", out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_unwritable_output_is_refused_and_leaves_nothing(tiny_run, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(BakeError, match="cannot write"):
        bake_run(tiny_run, blocker / "asset", extra_views=0)
    with pytest.raises(BakeError, match="not a directory"):
        bake_run(tiny_run, blocker, extra_views=0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_existing_asset_is_kept_unless_forced(tiny_run, tmp_path):
    out = tmp_path / "asset"
    out.mkdir()
    (out / "precious.txt").write_text("x")
    with pytest.raises(BakeError, match="not empty"):
        bake_run(tiny_run, out, extra_views=0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["asset"]
    assert (out / "precious.txt").exists()


def test_cli_bake_eval_and_render(tiny_run, tiny_asset, tmp_path, capsys):
    from heritage_nerf.cli.eval_asset import run_asset
    from heritage_nerf.cli.main import UsageError, main
    from heritage_nerf.render import cli_render_asset

    assert main(["bake", "--run", str(tmp_path / "nowhere"), "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a training run" in err[0]
    out = tmp_path / "forced"
    out.mkdir()
    (out / "old").write_text("x")
    torch.set_num_threads(1)
    assert main(["bake", "--run", str(tiny_run), "--out", str(out), "--extra-views", "0", "--force",
                 "--min-component", "0", "--device", "cpu"]) == 0
    text = capsys.readouterr().out
    assert "kept" in text and "MB" in text and "rays" in text and not (out / "old").exists()
    # the weakly seen regions beside it (measure/weak_list.py), counted in the output
    weak = json.loads((out / "weak_regions.json").read_text())
    assert f"weak regions: {weak['count']} (" in text and len(weak["regions"]) == weak["count"]
    assert all((out / r["thumbnail"]).is_file() for r in weak["regions"])
    c = _manifest(out)["counts"]
    assert c["extra_views"] == 0 and c["min_component"] == 0 and c["pruned_small"] == 0 == c["pruned_unseen"]
    assert main(["bake", "--run", str(tiny_run), "--out", str(tmp_path / "b"), "--min-component", "-1"]) == 2
    assert "--min-component" in capsys.readouterr().err

    asset, _ = tiny_asset
    args = argparse.Namespace(asset=str(asset), data=None, split="test", downscale=None, json=True, device="cpu")
    assert run_asset(args) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res["baked"]) == {"psnr", "ssim", "lpips", "psnr_matched", "psnr_right"} and res["views"] == 25
    # the exposure-matched figure is scored on the right half only; a colour map fitted on the
    # left can only bring the right half nearer its photo when the two halves share one exposure
    assert res["baked"]["psnr_matched"] > res["baked"]["psnr_right"] - 1.0
    assert 0 < res["asset_mb"] < 20 and res["baked"]["psnr"] > 12
    with pytest.raises(UsageError, match="not a baked asset"):
        run_asset(argparse.Namespace(**{**vars(args), "asset": str(tmp_path)}))

    frames = tmp_path / "frames"
    rargs = argparse.Namespace(asset=str(asset), data=str(SAMPLE), split="val", downscale=None, out=str(frames),
                               device="cpu")
    assert cli_render_asset(rargs) == 0
    names = sorted(p.name for p in frames.iterdir())
    assert len(names) == 10 and "r_0.png" in names and "r_10.png" in names
    with Image.open(frames / "r_0.png") as im:
        assert im.size == (50, 50) and im.mode == "RGB"


def test_evidence_map_counts_the_training_views(tiny_asset):
    """One evidence texel per kept quad; counts within the training views; the sampling of a
    100-px lego view is about focal / distance pixels per unit (138 px / 4 units ~ 35)."""
    from PIL import Image

    from heritage_nerf.bake import evidence

    asset, report = tiny_asset
    man = _manifest(asset)
    ev = man["evidence"]
    assert len(ev["pages"]) == len(man["pages"]) and ev["train_views"] > 0
    seen, ppu, used = [], [], 0
    for page, name in zip(man["pages"], ev["pages"]):
        img = np.asarray(Image.open(asset / name))
        P = man["patch"]
        assert img.shape == (page["height"] // P, page["width"] // P, 4)
        n, p, u = evidence.decode(img)
        used += int(u.sum())
        seen.append(n[u])
        ppu.append(p[u])
    seen, ppu = np.concatenate(seen), np.concatenate(ppu)
    assert used == man["counts"]["kept"]
    assert seen.max() <= ev["train_views"]
    # a kept quad no photo saw is one the extra views added to a piece the photos see
    assert 0 < (seen >= 1).sum() and (seen == 0).sum() <= man["counts"]["extra_only"]
    assert (ppu[seen >= 1] > 0).all() and (ppu[seen == 0] == 0).all()
    assert 10 < np.median(ppu[seen >= 1]) < 120
