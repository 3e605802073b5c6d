"""LPIPS-Alex v0.1: published values on the upstream examples, identity, shapes, devices."""

from __future__ import annotations

import pytest
import torch

from heritage_nerf.eval.lpips import LPIPS, to_nchw
from heritage_nerf.eval.lpips import lpips_distance as lpips

# Published LPIPS-Alex v0.1 distances for the upstream example images (reference.md §4).
EXPECTED = {"p0": 0.722, "p1": 0.138}


@pytest.fixture(scope="module")
def fake_model(fake_weight_arrays):
    return LPIPS(fake_weight_arrays)


@pytest.mark.shared_data
@pytest.mark.parametrize("other", ["p0", "p1"])
def test_published_values(lpips_model, lpips_examples, load_rgb01, other):
    ref = load_rgb01(lpips_examples["ref"]).float()
    img = load_rgb01(lpips_examples[other]).float()
    d = lpips(ref, img, model=lpips_model)
    assert d == pytest.approx(EXPECTED[other], abs=0.002)
    # A distance: symmetric.
    assert lpips(img, ref, model=lpips_model) == pytest.approx(d, abs=1e-6)


@pytest.mark.shared_data
def test_batch_matches_single(lpips_model, lpips_examples, load_rgb01):
    ref, p0, p1 = (load_rgb01(lpips_examples[k]).float() for k in ("ref", "p0", "p1"))
    a = torch.stack([ref, ref]).permute(0, 3, 1, 2)
    b = torch.stack([p0, p1]).permute(0, 3, 1, 2)
    d = lpips_model.distance(a, b)
    assert d.shape == (2,)
    assert float(d[0]) == pytest.approx(lpips(ref, p0, model=lpips_model), abs=1e-5)
    assert float(d[1]) == pytest.approx(lpips(ref, p1, model=lpips_model), abs=1e-5)


def test_self_distance_is_zero_real_weights(lpips_model):
    x = torch.rand(48, 40, 3, generator=torch.Generator().manual_seed(0))
    assert lpips(x, x, model=lpips_model) == 0.0


def test_self_distance_is_zero_and_positive_otherwise(fake_model):
    g = torch.Generator().manual_seed(1)
    x, y = torch.rand(40, 36, 3, generator=g), torch.rand(40, 36, 3, generator=g)
    assert lpips(x, x, model=fake_model) == 0.0
    assert lpips(x, y, model=fake_model) > 0.0


def test_layouts_agree(fake_model):
    x = torch.rand(1, 3, 33, 35, generator=torch.Generator().manual_seed(2))
    y = x.flip(-1)
    hwc = lambda t: t[0].permute(1, 2, 0)  # noqa: E731
    assert lpips(hwc(x), hwc(y), model=fake_model) == pytest.approx(
        float(fake_model.distance(x, y)[0]), abs=1e-6)
    assert to_nchw(hwc(x)).shape == (1, 3, 33, 35)


def test_gradients_flow_to_input(fake_model):
    # Usable as a training loss: the frozen weights get no grad, the input does.
    x = torch.rand(1, 3, 32, 32, requires_grad=True)
    fake_model(x, torch.rand(1, 3, 32, 32)).sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all()
    assert all(p.grad is None for p in fake_model.parameters())


def test_rejects_bad_inputs(fake_model):
    with pytest.raises(ValueError, match=r"\[H,W,3\] or \[N,3,H,W\]"):
        fake_model(torch.rand(32, 32), torch.rand(32, 32))
    with pytest.raises(ValueError, match="differ in shape"):
        fake_model(torch.rand(32, 32, 3), torch.rand(32, 33, 3))
    with pytest.raises(ValueError, match="at least 31x31"):
        fake_model(torch.rand(30, 64, 3), torch.rand(30, 64, 3))
    fake_model(torch.rand(31, 31, 3), torch.rand(31, 31, 3))  # the smallest that works


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_matches_cpu(fake_model):
    g = torch.Generator().manual_seed(3)
    x, y = torch.rand(64, 64, 3, generator=g), torch.rand(64, 64, 3, generator=g)
    cpu = lpips(x, y, model=fake_model)
    gpu_model = LPIPS(_arrays(fake_model))  # a copy: distance() moves its module to the input
    gpu = lpips(x.cuda(), y.cuda(), model=gpu_model)
    assert next(gpu_model.parameters()).is_cuda
    assert gpu == pytest.approx(cpu, abs=1e-4)


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_image_metrics_on_cuda(lpips_weights_file):
    from heritage_nerf.eval import image_metrics

    g = torch.Generator().manual_seed(4)
    x, y = torch.rand(64, 64, 3, generator=g), torch.rand(64, 64, 3, generator=g)
    on_gpu = image_metrics(x.cuda(), y.cuda())
    on_cpu = image_metrics(x, y)
    for k in on_cpu:
        assert on_gpu[k] == pytest.approx(on_cpu[k], abs=1e-4)


def _arrays(model: LPIPS) -> dict:
    """The module's weights back in the cache layout (to build an independent copy)."""
    out = {}
    for i, (conv, lin) in enumerate(zip(model.convs, model.lins)):
        out[f"conv{i}.weight"] = conv.weight.detach().cpu().numpy()
        out[f"conv{i}.bias"] = conv.bias.detach().cpu().numpy()
        out[f"lin{i}.weight"] = lin.weight.detach().cpu().numpy()
    return out
