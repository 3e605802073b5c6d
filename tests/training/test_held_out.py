"""Held-out PSNR at the end of each stage: emitted once per stage, from views never trained on,
and not counted as training time; frustum culling keeps cells a camera sees."""

from __future__ import annotations

import math
import time
from pathlib import Path

import torch
from test_backgrounds import _scene

from heritage_nerf.models.feature_mesh import ModelConfig
from heritage_nerf.models.space import BoxSpace
from heritage_nerf.training import events as ev
from heritage_nerf.training.carve import frustum_mask
from heritage_nerf.training.config import TrainConfig
from heritage_nerf.training.trainer import Trainer


def test_held_out_psnr_at_each_stage_end_is_not_training_time(monkeypatch):
    cfg = TrainConfig(model=ModelConfig(resolution=4, feature_dim=4, hidden=8, patch=3), steps=12,
                      carve_resolution=0, stage1_end=0.25, stage2_end=0.5, min_rays=32, max_rays=32,
                      holdout_views=2)
    events = []
    tr = Trainer(_scene(), cfg, "cpu", sink=events.append, holdout=_scene())
    from heritage_nerf.models import views

    real = views.render_view

    def slow(*a, **k):  # a held-out render that takes a visible time
        time.sleep(0.15)
        return real(*a, **k)

    monkeypatch.setattr(views, "render_view", slow)
    t0 = time.monotonic()
    tr.run()
    wall = time.monotonic() - t0
    held = [e for e in events if isinstance(e, ev.HeldOut)]
    assert [e.stage for e in held] == [1, 2, 3]
    assert all(e.views == 2 and math.isfinite(e.binary) for e in held)
    assert held[0].continuous is not None and math.isfinite(held[0].continuous)
    assert held[-1].continuous is None  # once opacity is frozen only the shipped model changes
    assert [e.step for e in held] == sorted(e.step for e in held)
    assert tr.elapsed < wall - 0.8  # the six held-out renders (>= 0.9 s) are not training time


class _Spoiler(Trainer):
    """A trainer whose last stage ruins the colour MLP: it must then ship the model as it began."""

    def train_step(self):
        out = super().train_step()
        if self.stage == 3:
            with torch.no_grad():
                for p in self.model.colour_mlp.parameters():
                    p.add_(torch.randn_like(p))
        return out


def test_a_last_stage_that_loses_held_out_ships_the_model_as_it_began():
    from heritage_nerf.data import load_scene
    from heritage_nerf.training.config import preset

    sample = Path(__file__).resolve().parents[2] / "samples" / "lego_100"
    train, test = load_scene(sample, "train", 4), load_scene(sample, "test", 4)
    cfg = preset("tiny")
    cfg.steps, cfg.minutes, cfg.max_rays, cfg.hits_per_step, cfg.holdout_views = 150, None, 512, 4096, 2
    cfg.patch_from_photos = False
    events = []
    tr = _Spoiler(train, cfg, "cpu", sink=events.append, holdout=test)
    summary = tr.run()
    kept = [e for e in events if isinstance(e, ev.ModelKept)]
    assert len(kept) == 1 and kept[0].last_psnr < kept[0].kept_psnr and kept[0].views == 2
    assert summary["kept"] == {"kept_psnr": kept[0].kept_psnr, "last_psnr": kept[0].last_psnr, "views": 2}
    assert tr._binary_held_out() == kept[0].kept_psnr  # the model now is the one measured then
    # the same run without the spoiling keeps its own last stage (or says why not)
    events.clear()
    plain = Trainer(train, cfg, "cpu", sink=events.append, holdout=test)
    summary = plain.run()
    held = [e for e in events if isinstance(e, ev.HeldOut)][-1]
    if summary["kept"] is None:
        assert plain._binary_held_out() == held.binary
    cfg.keep_better_model = False
    off = _Spoiler(train, cfg, "cpu", holdout=test).run()
    assert off["kept"] is None


def test_no_holdout_no_events():
    cfg = TrainConfig(model=ModelConfig(resolution=4, feature_dim=4, hidden=8), steps=4, carve_resolution=0,
                      min_rays=16, max_rays=16)
    events = []
    Trainer(_scene(), cfg, "cpu", sink=events.append).run()
    assert not any(isinstance(e, ev.HeldOut) for e in events)


def test_frustum_mask_keeps_what_a_camera_sees():
    # one camera at z = 3 looking down -z with a 90 degree field of view (f = W / 2) at a 4^3
    # grid over [-1, 1]^3: every cell is in front of it and inside the frustum at its depth
    space = BoxSpace(torch.zeros(3), 1.0, 4)
    c2w = torch.eye(4)[None].clone()
    c2w[0, 2, 3] = 3.0
    K = torch.tensor([[2.0, 2.0, 2.0, 2.0]])
    assert bool(frustum_mask(space, c2w, K, 4, 4, near=0.0, margin=0.0).all())
    # a narrow camera (f = 40 px for a 4 px image: 5.7 degrees) sees only the central column
    K = torch.tensor([[40.0, 40.0, 2.0, 2.0]])
    m = frustum_mask(space, c2w, K, 4, 4, near=0.0, margin=0.0).reshape(4, 4, 4)
    assert bool(m[1:3, 1:3, :].all()) and not bool(m[0].any()) and not bool(m[:, 3].any())
    # a camera looking away sees nothing; a near plane beyond the grid hides everything
    away = c2w.clone()
    away[0, :3, :3] = torch.diag(torch.tensor([-1.0, 1.0, -1.0]))
    assert not bool(frustum_mask(space, away, torch.tensor([[2.0, 2.0, 2.0, 2.0]]), 4, 4, 0.0, 0.0).any())
    assert not bool(frustum_mask(space, c2w, torch.tensor([[2.0, 2.0, 2.0, 2.0]]), 4, 4, near=4.5, margin=0.0).any())
