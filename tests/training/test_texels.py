"""training/texels: the texel patch of the last stage from the photos' pixel footprint.

By hand: an opaque cube seen face-on has its first quads on the plane through the front cells'
centres, each ``f * cell / depth`` pixels wide; the rule then asks for one texel step per pixel.
End to end: the patch a run chose is what its checkpoint, ``load_model`` and the bake use.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch

from heritage_nerf.bake import bake_run
from heritage_nerf.bake.sampling import look_at
from heritage_nerf.models.feature_mesh import FeatureMesh, ModelConfig
from heritage_nerf.models.views import Camera
from heritage_nerf.training import train
from heritage_nerf.training.run import load_model
from heritage_nerf.training.texels import choose_patch, estimate_mb, patch_for

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "lego_100"


def test_patch_rule_by_hand():
    # fern's footprint (8.42 px) and lattice quads: ceil + 1 = 10 texels, 12.2 MB estimated
    assert patch_for(8.42, 30233, 5, 17, 16.0) == (10, "footprint")
    assert estimate_mb(30233, 10) == pytest.approx(30233 * (100 * 3.7 + 33) / 1e6)
    # the fox: 5.67 px wants 7, but 109,722 quads at 6 would be 18.2 MB > 16: the floor, by budget
    assert patch_for(5.67, 109722, 5, 17, 16.0) == (5, "budget")
    # a budget between: the largest patch that fits (16e6 / 20000 = 800 B per quad -> 14)
    assert patch_for(20.0, 20000, 5, 17, 16.0) == (14, "budget")
    assert patch_for(40.0, 100, 5, 17, 16.0) == (17, "max_patch")
    assert patch_for(2.0, 100, 5, 17, 16.0) == (5, "model.patch")
    assert patch_for(float("nan"), 0, 5, 17, 16.0) == (5, "model.patch")  # nothing opaque seen


def _opaque_cube(n=8) -> FeatureMesh:
    m = FeatureMesh(ModelConfig(resolution=n, feature_dim=4, hidden=8, patch=5), centre=[0.0, 0.0, 0.0], half=1.0)
    with torch.no_grad():
        for p in m.opacity_mlp.parameters():
            p.zero_()
        m.opacity_mlp.layers[-1].bias.fill_(8.0)  # opacity 0.9997 everywhere
    m.requires_grad_(False)
    m.occupancy_binary = torch.ones(n ** 3, dtype=torch.bool)
    return m


def test_footprint_of_an_opaque_cube_seen_face_on():
    m = _opaque_cube()
    f, eye_z = 50.0, 3.0
    cams = [Camera(look_at(torch.tensor([0.0, 0.0, eye_z]), torch.zeros(3)), torch.tensor([f, f, 20.0, 20.0]), 40, 40)]
    c = choose_patch(m, cams, 5, 17, 16.0)
    # front quads: the plane z = 1 - cell / 2 = 0.875 through the front cells' centres, cell 0.25
    side = f * 0.25 / (eye_z - 0.875)
    assert c.side_px == pytest.approx(side, rel=1e-4)  # 5.88 px
    assert c.patch == math.ceil(side) + 1 == 7 and c.limit == "footprint"
    assert c.rays == 400  # a 2-pixel lattice on 40 x 40
    # the view covers +-0.85 of the +-0.875 plane: all 7 x 7 front quads, nothing else
    assert c.quads == 49
    assert choose_patch(m, cams, 5, 17, estimate_mb(49, 6)).patch == 6  # the budget binds
    # nearer, the quads look bigger
    near = [Camera(look_at(torch.tensor([0.0, 0.0, 2.0]), torch.zeros(3)), torch.tensor([f, f, 20.0, 20.0]), 40, 40)]
    assert choose_patch(m, near, 5, 17, 16.0).side_px == pytest.approx(f * 0.25 / (2.0 - 0.875), rel=1e-4)


def test_the_chosen_patch_is_what_the_run_saves_loads_and_bakes(tmp_path):
    # lego at 100 px on an 8^3 grid: quads ~10 px wide, so the last stage gets more than 5 texels
    run = tmp_path / "run"
    over = {"model": {"resolution": 8, "patch": 5}, "max_rays": 512, "hits_per_step": 4096, "holdout_views": 0}
    train(SAMPLE, run, preset="tiny", steps=40, downscale=1, device="cpu", overrides=over)
    events = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    chosen = [e for e in events if e["event"] == "patchchosen"]
    assert len(chosen) == 1 and chosen[0]["patch"] > 5 and chosen[0]["limit"] == "footprint"
    p = chosen[0]["patch"]
    model, info, _, _ = load_model(run, "cpu")
    assert info.config.model.patch == 5 and model.patch == p  # the config keeps what was asked
    rep = bake_run(run, tmp_path / "asset")
    manifest = json.loads((tmp_path / "asset" / "manifest.json").read_text())
    assert manifest["patch"] == p and not any("differs" in n for n in rep.notes)
