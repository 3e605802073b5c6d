"""PSNR, image_metrics and mean_metrics."""

from __future__ import annotations

import math

import pytest
import torch

import heritage_nerf.eval as ev
from heritage_nerf.eval import image_metrics, mean_metrics, psnr
from heritage_nerf.eval.lpips import LPIPS


@pytest.fixture(scope="module")
def fake_model(fake_weight_arrays):
    return LPIPS(fake_weight_arrays)


def test_psnr_hand_computed():
    gt = torch.zeros(8, 9, 3, dtype=torch.float64)  # float64: 0.1 in float32 is off by 1e-9
    assert psnr(gt + 0.1, gt) == pytest.approx(20.0, abs=1e-9)  # MSE 0.01
    assert psnr(gt + 1.0, gt) == pytest.approx(0.0, abs=1e-12)  # MSE 1
    half = gt.clone()
    half[:4] = 0.1  # 4 of 8 rows differ by 0.1: MSE = 0.01 / 2
    assert psnr(half, gt) == pytest.approx(-10 * math.log10(0.01 * 0.5), abs=1e-9)


def test_psnr_identical_is_inf_and_shapes_checked():
    x = torch.rand(4, 4, 3)
    assert psnr(x, x) == math.inf
    with pytest.raises(ValueError, match=r"\[H,W,3\]"):
        psnr(torch.rand(4, 4, 3), torch.rand(4, 5, 3))
    with pytest.raises(ValueError, match=r"\[H,W,3\]"):
        psnr(torch.rand(4, 4), torch.rand(4, 4))


def test_image_metrics_keys_and_values(fake_model):
    g = torch.Generator().manual_seed(0)
    x = torch.rand(40, 40, 3, generator=g)
    y = (x + 0.05 * torch.randn(40, 40, 3, generator=g)).clamp(0, 1)
    m = image_metrics(x, y, lpips=fake_model)
    assert set(m) == {"psnr", "ssim", "lpips"}
    assert all(isinstance(v, float) for v in m.values())
    assert m["psnr"] == pytest.approx(psnr(x, y))
    assert m["ssim"] == pytest.approx(ev.ssim(x, y))
    assert m["lpips"] > 0
    same = image_metrics(x, x, lpips=fake_model)
    assert same["psnr"] == math.inf and same["ssim"] == pytest.approx(1.0) and same["lpips"] == 0.0


def test_image_metrics_default_model_is_shared(lpips_weights_file):
    from heritage_nerf.eval.lpips import shared_lpips

    x = torch.rand(32, 32, 3)
    image_metrics(x, x)
    assert shared_lpips("cpu") is shared_lpips(torch.device("cpu"))


def test_mean_metrics_averages_per_image(fake_model):
    g = torch.Generator().manual_seed(1)
    preds = [torch.rand(32, 36, 3, generator=g), torch.rand(40, 32, 3, generator=g)]
    gts = [torch.rand(32, 36, 3, generator=g), torch.rand(40, 32, 3, generator=g)]
    per = [image_metrics(p, t, lpips=fake_model) for p, t in zip(preds, gts)]
    mean = mean_metrics(preds, gts, lpips=fake_model)
    for k in ("psnr", "ssim", "lpips"):
        assert mean[k] == pytest.approx((per[0][k] + per[1][k]) / 2)
    with pytest.raises(ValueError, match="2 predictions but 1"):
        mean_metrics(preds, gts[:1], lpips=fake_model)
    with pytest.raises(ValueError, match="at least one"):
        mean_metrics([], [], lpips=fake_model)


def test_package_exports():
    for name in ("psnr", "ssim", "image_metrics", "mean_metrics", "LPIPS", "lpips_distance"):
        assert callable(getattr(ev, name)), name
    assert ev.LPIPS is LPIPS
    import heritage_nerf.eval.lpips as lpips_module  # the module, not shadowed by a function

    assert lpips_module.LPIPS is LPIPS
