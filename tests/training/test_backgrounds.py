"""Trainer sampling: random backgrounds while opacity learns, the scene's own once it is frozen."""

from __future__ import annotations

import torch

from heritage_nerf.data.scene import Scene
from heritage_nerf.models.feature_mesh import ModelConfig
from heritage_nerf.training.config import TrainConfig
from heritage_nerf.training.trainer import Trainer


def _scene() -> Scene:
    # 2 images of 4x4 on white: the left half an opaque red object, the right half empty
    n, h, w = 2, 4, 4
    alpha = torch.zeros(n, h, w)
    alpha[..., :2] = 1.0
    red = torch.tensor([1.0, 0.0, 0.0])
    white = torch.ones(3)
    images = alpha[..., None] * red + (1 - alpha[..., None]) * white
    c2w = torch.eye(4).expand(n, 4, 4).clone()
    c2w[:, 2, 3] = 3.0
    return Scene(images=images, c2w=c2w, intrinsics=torch.tensor([[4.0, 4.0, 2.0, 2.0]] * n), names=["a", "b"],
                 scene_box=torch.tensor([[-1.0] * 3, [1.0] * 3]), background=white, masks=alpha)


def _trainer() -> Trainer:
    cfg = TrainConfig(model=ModelConfig(resolution=4, feature_dim=4, hidden=8), steps=10, carve_resolution=0)
    return Trainer(_scene(), cfg, "cpu")


def test_random_backgrounds_replace_only_the_empty_part():
    tr = _trainer()
    o, d, target, depth, bg, _, _ = tr._sample(256, 1, random_bg=True)
    assert bg is not None and bg.shape == (256, 3) and depth is None
    red = torch.tensor([1.0, 0.0, 0.0])
    # each target is either the object's red (mask 1) or exactly its own random background (mask 0)
    is_red = (target - red).abs().amax(-1) < 1e-6
    is_bg = (target - bg).abs().amax(-1) < 1e-6
    assert (is_red | is_bg).all() and is_red.any() and is_bg.any()
    assert not torch.allclose(bg, torch.ones_like(bg))


def test_frozen_stage_uses_the_scene_background():
    tr = _trainer()
    o, d, target, depth, bg, _, _ = tr._sample(256, 2, random_bg=False)
    assert bg is None and o.shape == (1024, 3) and target.shape == (256, 3)
    white, red = torch.ones(3), torch.tensor([1.0, 0.0, 0.0])
    ok = ((target - white).abs().amax(-1) < 1e-6) | ((target - red).abs().amax(-1) < 1e-6)
    assert ok.all()
    assert TrainConfig().random_background_binary is False


def test_train_step_switches_backgrounds_at_the_frozen_stage(monkeypatch):
    seen = []
    for stage1_end, stage2_end, want in ((1.0, 1.0, True), (0.0, 0.0, False)):
        tr = _trainer()
        tr.cfg.stage1_end, tr.cfg.stage2_end = stage1_end, stage2_end
        real = tr._sample

        def spy(n, s, random_bg=True, real=real):
            seen.append(random_bg)
            return real(n, s, random_bg)

        monkeypatch.setattr(tr, "_sample", spy)
        stats = tr.train_step()
        assert stats["stage"] == (1 if want else 3) and seen[-1] is want
