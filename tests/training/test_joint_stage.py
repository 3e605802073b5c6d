"""The joint stage on supersampled pixels: per-pixel backgrounds reach every sub-ray of the
continuous image, the binary image is per pixel, and one training step moves the opacity."""

from __future__ import annotations

import torch
from test_backgrounds import _scene

from heritage_nerf.models.feature_mesh import FeatureMesh, ModelConfig
from heritage_nerf.training.config import TrainConfig
from heritage_nerf.training.trainer import Trainer


def _model_and_rays(n_rays: int):
    """A resolution-8 mesh with random features and geometry, and rays from one point through
    it (some miss it)."""
    g = torch.Generator().manual_seed(0)
    m = FeatureMesh(ModelConfig(resolution=8, feature_dim=4, hidden=8), centre=[0.0, 0.0, 0.0], half=1.0)
    m.table.data = torch.randn(m.table.shape, generator=g) * 2.0
    m.offsets.data = (torch.rand(m.offsets.shape, generator=g) * 2 - 1) * 0.3
    target = (torch.rand(n_rays, 3, generator=g) * 2 - 1) * 1.5
    origin = torch.tensor([0.3, 0.2, 3.0])
    d = target - origin
    return m, origin.expand(n_rays, 3).clone(), d / d.norm(dim=-1, keepdim=True)


def test_per_pixel_background_reaches_each_sub_ray():
    m, o, d = _model_and_rays(4 * 12)  # 12 pixels of 2x2 sub-rays
    bg = torch.rand(12, 3, generator=torch.Generator().manual_seed(1))
    out = m.render(o, d, bg, continuous=True, binary=True, supersample=2)
    assert out["rgb"].shape == (48, 3) and out["rgb_binary"].shape == (12, 3)
    # the continuous image equals a render with the background spelled out per sub-ray
    ref = m.render(o, d, bg.repeat_interleave(4, 0), continuous=True, binary=False)
    assert torch.allclose(out["rgb"], ref["rgb"], atol=1e-6)
    # and the binary image blends the pixel's own background by coverage
    cov = out["acc_binary"]
    assert (cov < 1).any(), "some pixel must be partly uncovered for this test to mean anything"
    empty = cov == 0
    if empty.any():
        assert torch.allclose(out["rgb_binary"][empty], bg[empty])


def test_joint_step_samples_pixels_and_trains_opacity(monkeypatch):
    cfg = TrainConfig(model=ModelConfig(resolution=4, feature_dim=4, hidden=8), steps=10, carve_resolution=0,
                      stage1_end=0.0, stage2_end=1.0, supersample_joint=True, binarize_weight=0.01,
                      min_rays=64, max_rays=64)
    tr = Trainer(_scene(), cfg, "cpu")
    seen = []
    real = tr._sample

    def spy(n, s, random_bg=True):
        seen.append((n, s, random_bg))
        return real(n, s, random_bg)

    monkeypatch.setattr(tr, "_sample", spy)
    before = [p.detach().clone() for p in tr.model.opacity_mlp.parameters()]
    tr.step = 1  # w > 0: the binary loss and the binarisation term are on
    stats = tr.train_step()
    assert stats["stage"] == 2 and seen[-1] == (16, 2, True) and stats["rays"] == 64
    assert torch.isfinite(torch.tensor(stats["loss"]))
    moved = [not torch.equal(a, b.detach()) for a, b in zip(before, tr.model.opacity_mlp.parameters())]
    assert any(moved)


def test_supersampled_joint_stage_is_the_default():
    assert TrainConfig().supersample_joint is True and TrainConfig().binarize_weight > 0


def test_sub_rays_carry_their_pixels_depth():
    scene = _scene()
    scene.depths = torch.full((2, 4, 4), 2.5)
    scene.depths[:, :, 2:] = 4.0
    cfg = TrainConfig(model=ModelConfig(resolution=4, feature_dim=4, hidden=8), steps=10, carve_resolution=0)
    tr = Trainer(scene, cfg, "cpu")
    o, d, target, depth, bg, _, _ = tr._sample(32, 2)
    assert depth is not None and depth.shape == (128,) and o.shape == (128, 3)
    z = depth * (d * torch.tensor([0.0, 0.0, -1.0])).sum(-1)  # distance along the ray -> z-depth
    # each pixel's four sub-rays share one z-depth, one of the two in the map
    zp = z.reshape(32, 4)
    assert torch.allclose(zp, zp[:, :1].expand(32, 4), atol=1e-5)
    assert bool(((zp[:, 0] - 2.5).abs() < 1e-5).logical_or((zp[:, 0] - 4.0).abs() < 1e-5).all())


def _joint_step_with_depth(depth_weight_binary: float):
    scene = _scene()
    scene.depths = torch.full((2, 4, 4), 2.5)
    cfg = TrainConfig(model=ModelConfig(resolution=4, feature_dim=4, hidden=8), steps=10, carve_resolution=0,
                      stage1_end=0.0, stage2_end=1.0, supersample_joint=True, min_rays=64, max_rays=64,
                      depth_weight=1.0, depth_weight_binary=depth_weight_binary)
    tr = Trainer(scene, cfg, "cpu")
    tr.step = 1  # w > 0
    return tr.train_step()


def test_joint_step_puts_the_depth_loss_on_the_binary_depth_too():
    torch.manual_seed(0)
    on = _joint_step_with_depth(1.0)
    assert on["stage"] == 2 and torch.isfinite(torch.tensor(on["loss"]))
    # per pixel (16 pixels of 2x2 sub-rays): an error against the 2.5 map, not a shape broadcast
    assert 0 < on["extra"]["depth_rmse_binary"] < 10
    torch.manual_seed(0)
    off = _joint_step_with_depth(0.0)
    assert "depth_rmse_binary" not in off["extra"] and off["loss"] < on["loss"]
