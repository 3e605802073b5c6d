"""A run started from a previous run's model (photos added to a capture; training/warm)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

from heritage_nerf.training import RunError, train
from heritage_nerf.training.run import load_model
from heritage_nerf.training.warm import same_space

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "lego_100"
SMALL = {"max_rays": 512, "hits_per_step": 4096, "holdout_views": 0}


@pytest.fixture(scope="module")
def first_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("warm") / "first"
    train(SAMPLE, out, preset="tiny", steps=60, downscale=4, device="cpu", overrides=dict(SMALL))
    return out


def test_second_run_starts_from_the_previous_continuous_model(first_run, tmp_path):
    from heritage_nerf.data import load_scene
    from heritage_nerf.training.config import preset
    from heritage_nerf.training.trainer import Trainer
    from heritage_nerf.training.warm import warm_start

    prev, info, meta, extra = load_model(first_run, "cpu")
    assert prev.opacity_frozen  # a finished run: its continuous model is the snapshot
    cfg = preset("tiny")
    cfg.steps, cfg.minutes = 20, None
    cfg.model = info.config.model
    for k, v in SMALL.items():
        setattr(cfg, k, v)
    cfg.carve_resolution, cfg.carve_steps = 16, 10  # a fresh run of this config carves first
    tr = Trainer(load_scene(SAMPLE, "train", 4), cfg, "cpu")
    assert tr.coarse is not None
    warm_start(tr, prev, extra["background"])
    m = tr.model
    assert tr.coarse is None and not m.opacity_frozen
    assert torch.equal(m.table, prev.frozen_table) and torch.equal(m.offsets, prev.offsets)
    for a, b in ((m.texture_mlp, prev.snap_texture_mlp), (m.colour_mlp, prev.snap_colour_mlp),
                 (m.opacity_mlp, prev.opacity_mlp)):
        for (ka, va), (kb, vb) in zip(a.state_dict().items(), b.state_dict().items()):
            assert ka == kb and torch.equal(va, vb), ka
    assert torch.allclose(torch.sigmoid(tr.bg_logit), extra["background"].float(), atol=1e-4)
    # the same continuous image as the previous run's snapshot, before any step
    o = torch.tensor([[0.0, -4.0, 0.5]]).repeat(64, 1)
    d = torch.nn.functional.normalize(torch.stack([torch.linspace(-0.3, 0.3, 64), torch.ones(64),
                                                   torch.zeros(64)], 1), dim=1)
    with torch.no_grad():
        want = prev.render(o, d, None, continuous=True, binary=False)["rgb"]
        m.occupancy = prev.occupancy.clone()  # the same cells searched, to compare images exactly
        got = m.render(o, d, None, continuous=True, binary=False)["rgb"]
    assert torch.allclose(got, want, atol=1e-5)


def test_train_init_from_records_it_and_trains(first_run, tmp_path):
    out = tmp_path / "second"
    res = train(SAMPLE, out, preset="tiny", steps=30, downscale=4, device="cpu", overrides=dict(SMALL),
                init_from=first_run)
    assert res["step"] == 30
    rec = json.loads((out / "config.json").read_text())
    assert rec["init_from"]["run"] == str(first_run.resolve()) and rec["init_from"]["steps"] == 60
    events = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert not any(e.get("event") == "stagechanged" and e.get("stage") == 0 for e in events)  # no carving


def test_init_from_another_box_is_refused_before_anything_is_written(first_run, tmp_path):
    scene = tmp_path / "moved"
    shutil.copytree(SAMPLE, scene)
    for name in ("transforms_train.json", "transforms_test.json", "transforms_val.json"):
        p = scene / name
        t = json.loads(p.read_text())
        t["aabb"] = [[-2.0, -2.0, -2.0], [2.0, 2.0, 2.0]]  # another scene box than the first run's
        p.write_text(json.dumps(t))
    with pytest.raises(RunError, match="another scene box or grid"):
        train(scene, tmp_path / "run", preset="tiny", steps=5, downscale=4, device="cpu", init_from=first_run)
    assert not (tmp_path / "run").exists()


def test_same_space_compares_numbers_with_a_tolerance():
    a = {"kind": "box", "centre": [0.0, 0.0, 1.0], "half": 1.5, "res": 64}
    assert same_space(a, {**a, "centre": [0.0, 0.0, 1.0 + 1e-9]})
    assert not same_space(a, {**a, "half": 1.6})
    assert not same_space(a, {**a, "res": 32})
    assert not same_space(a, {**a, "kind": "contract"})


def test_the_sky_carries_over(tmp_path):
    """A contracted run's sky (models/sky) starts where the previous run left it."""
    from heritage_nerf.data import load_scene
    from heritage_nerf.training.config import preset
    from heritage_nerf.training.trainer import Trainer
    from heritage_nerf.training.warm import warm_start

    overrides = {**SMALL, "model": {"sky": 3}}
    train(SAMPLE, tmp_path / "first", preset="tiny", steps=40, downscale=4, device="cpu", kind="unbounded",
          overrides=overrides)
    prev, info, _, extra = load_model(tmp_path / "first", "cpu")
    assert prev.sky is not None and float(prev.sky.logits.abs().max()) > 0  # it trained
    cfg = preset("tiny")
    cfg.steps, cfg.minutes = 20, None
    cfg.model = info.config.model
    for k, v in SMALL.items():
        setattr(cfg, k, v)
    scene = load_scene(SAMPLE, "train", 4)
    scene.kind = "unbounded"
    tr = Trainer(scene, cfg, "cpu")
    assert tr.model.sky is not None and float(tr.model.sky.logits.abs().max()) == 0.0
    warm_start(tr, prev, extra["background"])
    assert torch.equal(tr.model.sky.logits, prev.sky.logits)
