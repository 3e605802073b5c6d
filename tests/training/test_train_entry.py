"""``train()`` trains exactly what a hand-built :class:`Trainer` trains (same seed, same steps).

Issue 28 found a forward-facing scene 3 dB worse through ``train()`` than in an in-process
screening run; whatever the cause, the entry point must add nothing of its own: same config
(through its JSON round trip), same scene, same random stream, so the same model bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import torch

from heritage_nerf.data import load_scene
from heritage_nerf.training import train
from heritage_nerf.training.config import TrainConfig, preset
from heritage_nerf.training.run import load_model
from heritage_nerf.training.trainer import Trainer

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "lego_100"
OVERRIDES = {"max_rays": 512, "hits_per_step": 4096, "holdout_views": 1, "distortion_weight": 0.01,
             "weight_cull": 0.005, "weight_cull_after": 10, "weight_cull_every": 10}


def test_train_entry_point_matches_a_hand_built_trainer(tmp_path):
    before = torch.get_num_threads()
    torch.set_num_threads(1)  # bit-exact comparison: one thread, one summation order
    try:
        train(SAMPLE, tmp_path / "run", preset="tiny", steps=40, downscale=4, device="cpu", overrides=dict(OVERRIDES))
        model, info, meta, _ = load_model(tmp_path / "run", "cpu")
        cfg = preset("tiny")
        cfg.steps, cfg.minutes = 40, None
        for k, v in OVERRIDES.items():
            setattr(cfg, k, v)
        assert TrainConfig.from_json(info.config.to_json()) == cfg
        scene = load_scene(SAMPLE, "train", 4)
        hand = Trainer(scene, cfg, "cpu", holdout=load_scene(SAMPLE, "test", 4))
        hand.run()
    finally:
        torch.set_num_threads(before)
    assert meta["step"] == hand.step == 40
    got, want = model.state_dict(), hand.model.state_dict()
    assert got.keys() == want.keys()
    for k in want:
        if k == "_extra_state":  # the texel patch (plain values)
            assert got[k] == want[k]
            continue
        assert torch.equal(got[k].cpu(), want[k].cpu()), k
