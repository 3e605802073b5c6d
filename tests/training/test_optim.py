"""training/optim: the row-sparse ("lazy") Adam against torch.optim.Adam and by hand,
with the native kernel and with the plain-torch branch."""

from __future__ import annotations

import math

import pytest
import torch

from heritage_nerf.functional import native
from heritage_nerf.functional.rowgrad import RowGrad
from heritage_nerf.training.optim import RowSparseAdam

BETAS, EPS, LR = (0.9, 0.99), 1e-15, 0.01
EVERY = torch.tensor([1, 3, 5, 6])  # rows touched on every step
ONCE = 7  # touched on step 3 only

PATHS = [pytest.param(True, id="native", marks=pytest.mark.skipif(
    not native.available(), reason="native kernels unavailable")), pytest.param(False, id="torch")]


@pytest.fixture
def path(request, monkeypatch):
    if not request.param:  # the HNERF_NO_NATIVE branch
        monkeypatch.setattr(native, "available", lambda: False)
    return request.param


def grads(step, C=3):
    g = torch.Generator().manual_seed(100 + step)
    return torch.randn(len(EVERY), C, generator=g) * (1 + step), torch.randn(1, C, generator=g)


def run_sparse(steps, T=12, C=3, start=None, opt_state=None):
    g = torch.Generator().manual_seed(0)
    p = torch.nn.Parameter(torch.randn(T, C, generator=g) if start is None else start.clone())
    sink = RowGrad(p)
    opt = RowSparseAdam([(p, sink, LR)], betas=BETAS, eps=EPS)
    if opt_state is not None:
        opt.load_state_dict(opt_state)
    for s in range(opt.step_count + 1, opt.step_count + steps + 1):
        ge, go = grads(s, C)
        sink.add(ge[:2], EVERY[:2])  # rows may be added in several pieces, accumulating
        sink.add(ge[2:], EVERY[2:])
        if s == 3:
            sink.add(go, torch.tensor([ONCE]))
        opt.step()
        assert int(sink.touched.sum()) == 0 and float(sink.grad.abs().sum()) == 0  # cleared
    return p, opt


@pytest.mark.parametrize("path", PATHS, indirect=True)
def test_rows_touched_every_step_match_torch_adam(path):
    start = torch.randn(12, 3, generator=torch.Generator().manual_seed(0))
    p, _ = run_sparse(6, start=start)
    ref = torch.nn.Parameter(start[EVERY].clone())
    adam = torch.optim.Adam([ref], lr=LR, betas=BETAS, eps=EPS)
    for s in range(1, 7):
        ref.grad = grads(s)[0]
        adam.step()
    assert torch.allclose(p.data[EVERY], ref.data, atol=1e-6, rtol=0)
    assert float((p.data[EVERY] - start[EVERY]).abs().min()) > 1e-3  # they did move


@pytest.mark.parametrize("path", PATHS, indirect=True)
def test_only_touched_rows_change(path):
    start = torch.randn(12, 3, generator=torch.Generator().manual_seed(0))
    p, _ = run_sparse(2, start=start)
    changed = (p.data != start).any(1)
    want = torch.zeros(12, dtype=torch.bool)
    want[EVERY] = True
    assert torch.equal(changed, want)  # row 7 is touched only on step 3


@pytest.mark.parametrize("path", PATHS, indirect=True)
def test_lazy_row_uses_global_step_bias_correction(path):
    start = torch.randn(12, 3, generator=torch.Generator().manual_seed(0))
    p, _ = run_sparse(4, start=start)
    # row 7 saw one gradient g, at step 3: m = 0.1 g, v = 0.01 g^2 (no later updates: untouched)
    g = grads(3)[1][0]
    b1, b2 = BETAS
    m, v = (1 - b1) * g, (1 - b2) * g * g
    upd = LR * (m / (1 - b1 ** 3)) / ((v / (1 - b2 ** 3)).sqrt() + EPS)
    assert torch.allclose(p.data[ONCE], start[ONCE] - upd, atol=1e-6)
    # |update| = lr * 0.1 / (1 - .9^3) / sqrt(.01 / (1 - .99^3)) for every component
    mag = LR * (0.1 / (1 - 0.9 ** 3)) / math.sqrt(0.01 / (1 - 0.99 ** 3))
    assert torch.allclose((p.data[ONCE] - start[ONCE]).abs(), torch.full((3,), mag), atol=1e-6)


@pytest.mark.parametrize("path", PATHS, indirect=True)
def test_frozen_parameter_is_not_updated_but_sink_is_cleared(path):
    p = torch.nn.Parameter(torch.ones(5, 2))
    sink = RowGrad(p)
    opt = RowSparseAdam([(p, sink, LR)])
    p.requires_grad_(False)
    sink.add(torch.ones(2, 2), torch.tensor([0, 4]))
    opt.step()
    assert torch.equal(p.data, torch.ones(5, 2))
    assert int(sink.touched.sum()) == 0 and float(sink.grad.abs().sum()) == 0


@pytest.mark.parametrize("path", PATHS, indirect=True)
def test_lr_scale_and_state_round_trip(path):
    start = torch.randn(12, 3, generator=torch.Generator().manual_seed(0))
    full, _ = run_sparse(5, start=start)
    half, opt = run_sparse(3, start=start)
    resumed, opt2 = run_sparse(2, start=half.data, opt_state=opt.state_dict())
    assert opt2.step_count == 5
    assert torch.allclose(resumed.data, full.data, atol=1e-7)
    # the first Adam step moves each component by lr (m/bc1 = g, sqrt(v/bc2) = |g|)
    p = torch.nn.Parameter(torch.zeros(4, 2))
    sink = RowGrad(p)
    opt = RowSparseAdam([(p, sink, 0.1)])
    opt.set_lr_scale(0.5)
    sink.add(torch.tensor([[3.0, -0.2]]), torch.tensor([2]))
    opt.step()
    assert torch.allclose(p.data[2], torch.tensor([-0.05, 0.05]), atol=1e-6)
    assert float(p.data[[0, 1, 3]].abs().sum()) == 0
