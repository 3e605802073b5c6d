"""functional/composite: transmittance, weights, straight-through binarisation, compositing."""

from __future__ import annotations

import pytest
import torch

from heritage_nerf.functional import composite as comp


def test_transmittance_and_weights_hand_values():
    alpha = torch.tensor([[0.5, 0.5, 1.0, 0.3]])
    T, T_final = comp.transmittance(alpha)
    assert torch.allclose(T, torch.tensor([[1.0, 0.5, 0.25, 0.0]]))
    assert torch.allclose(T * alpha, torch.tensor([[0.5, 0.25, 0.25, 0.0]]))
    assert float(T_final) == 0.0  # exactly: an alpha of 1 blocks everything
    alpha = torch.tensor([[0.2, 0.5, 0.25]])
    T, T_final = comp.transmittance(alpha)
    assert torch.allclose(T, torch.tensor([[1.0, 0.8, 0.4]]))
    assert torch.allclose(T_final, torch.tensor([0.3]))
    # weights plus what passes always sum to 1
    assert torch.allclose((T * alpha).sum(1) + T_final, torch.ones(1))


def test_transmittance_rows_are_independent_and_exact_for_binary():
    alpha = torch.tensor([[1.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.5]])
    T, T_final = comp.transmittance(alpha)
    assert torch.equal(T, torch.tensor([[1.0, 0.0, 0.0], [1.0, 1.0, 1.0], [1.0, 1.0, 0.0]]))
    assert torch.equal(T_final, torch.tensor([0.0, 1.0, 0.0]))


def test_transmittance_with_no_hits():
    T, T_final = comp.transmittance(torch.zeros(3, 0))
    assert T.shape == (3, 0) and torch.equal(T_final, torch.ones(3))


def test_padding_zeros_change_nothing():
    g = torch.Generator().manual_seed(0)
    alpha = torch.rand(5, 3, generator=g)
    colour = torch.rand(5, 3, 3, generator=g)
    bg = torch.tensor([0.1, 0.7, 0.3])
    T, Tf = comp.transmittance(alpha)
    want = comp.composite(T * alpha, colour, Tf, bg)
    pad_alpha = torch.cat([alpha, torch.zeros(5, 4)], 1)
    pad_colour = torch.cat([colour, torch.full((5, 4, 3), 123.0)], 1)  # garbage behind padding
    T2, Tf2 = comp.transmittance(pad_alpha)
    assert torch.allclose(T2[:, :3], T) and torch.allclose(Tf2, Tf)
    got = comp.composite(T2 * pad_alpha, pad_colour, Tf2, bg)
    assert torch.allclose(got, want, atol=1e-6)


def test_transmittance_gradient_hand_value():
    # accumulated opacity 1 - (1 - a1)(1 - a2): d/da1 = 1 - a2, d/da2 = 1 - a1
    alpha = torch.tensor([[0.3, 0.6]], requires_grad=True)
    T, Tf = comp.transmittance(alpha)
    (g,) = torch.autograd.grad((T * alpha).sum(), alpha)
    assert torch.allclose(g, torch.tensor([[0.4, 0.7]]))
    (g,) = torch.autograd.grad(comp.transmittance(alpha)[1].sum(), alpha)
    assert torch.allclose(g, torch.tensor([[-0.4, -0.7]]))


def test_binarize_forward_is_strict_threshold():
    alpha = torch.tensor([0.0, 0.2, 0.5, 0.5001, 0.9, 1.0])
    assert torch.equal(comp.binarize(alpha), torch.tensor([0.0, 0.0, 0.0, 1.0, 1.0, 1.0]))


def test_binarize_gradient_is_identity():
    g = torch.Generator().manual_seed(1)
    alpha = torch.rand(4, 6, generator=g).requires_grad_(True)
    c = torch.randn(4, 6, generator=g)
    (grad,) = torch.autograd.grad((comp.binarize(alpha) * c).sum(), alpha)
    assert torch.allclose(grad, c)


def test_binary_compositing_takes_the_first_opaque_hit():
    alpha = comp.binarize(torch.tensor([[0.3, 0.8, 0.9], [0.1, 0.2, 0.4]]))
    T, Tf = comp.transmittance(alpha)
    w = T * alpha
    assert torch.equal(w, torch.tensor([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0]]))
    colour = torch.tensor([[[1.0, 0, 0], [0, 1, 0], [0, 0, 1]]]).expand(2, 3, 3)
    out = comp.composite(w, colour, Tf, torch.tensor([0.5, 0.5, 0.5]))
    assert torch.equal(out, torch.tensor([[0.0, 1.0, 0.0], [0.5, 0.5, 0.5]]))


def test_composite_with_background():
    # one half-transparent red hit in front of white: (1, .5, .5)
    alpha = torch.tensor([[0.5]])
    T, Tf = comp.transmittance(alpha)
    red = torch.tensor([[[1.0, 0.0, 0.0]]])
    out = comp.composite(T * alpha, red, Tf, torch.ones(3))
    assert torch.allclose(out, torch.tensor([[1.0, 0.5, 0.5]]))
    # no background: black behind
    assert torch.allclose(comp.composite(T * alpha, red, Tf), torch.tensor([[0.5, 0.0, 0.0]]))
    # per-ray background [R, C]
    alpha = torch.tensor([[0.5, 0.0], [0.25, 0.5]])
    T, Tf = comp.transmittance(alpha)
    vals = torch.tensor([[[0.2, 0.4, 0.6], [9.0, 9, 9]], [[1.0, 1, 1], [0.0, 0, 0]]])
    bg = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    out = comp.composite(T * alpha, vals, Tf, bg)
    # row 0: .5 * (.2, .4, .6) + .5 * (1, 0, 0); row 1: .25 * 1 + 0.375 * 0 + 0.375 * (0, 0, 1)
    want = torch.tensor([[0.6, 0.2, 0.3], [0.25, 0.25, 0.625]])
    assert torch.allclose(out, want)


def test_packed_composite_is_the_dense_one():
    g = torch.Generator().manual_seed(0)
    R, K, C = 7, 5, 3
    w = torch.rand(R, K, generator=g, dtype=torch.float64, requires_grad=True)
    v = torch.rand(R, K, C, generator=g, dtype=torch.float64)
    keep = torch.rand(R, K, generator=g) < 0.6  # hits without a value weigh nothing
    t_final = torch.rand(R, generator=g, dtype=torch.float64)
    bg = torch.tensor([0.2, 0.4, 0.6], dtype=torch.float64)
    lin = keep.reshape(-1).nonzero()[:, 0]
    vals = v.reshape(-1, C)[lin].requires_grad_()
    dense_v = torch.zeros(R * K, C, dtype=torch.float64).index_copy(0, lin, vals).reshape(R, K, C)
    want = comp.composite(w, dense_v, t_final, bg)
    got = comp.composite_packed(w.reshape(-1)[lin], vals, lin // K, t_final, bg)
    assert torch.allclose(got, want, atol=1e-12)
    gw, gv = torch.autograd.grad(want.square().sum(), (w, vals))
    hw, hv = torch.autograd.grad(got.square().sum(), (w, vals))
    assert torch.allclose(hw, gw, atol=1e-12) and torch.allclose(hv, gv, atol=1e-12)


@pytest.mark.parametrize("binary", [False, True])
def test_packed_transmittance_matches_the_padded_one(binary):
    g = torch.Generator().manual_seed(1)
    count = torch.tensor([3, 0, 5, 1, 4])
    start = torch.cumsum(count, 0) - count
    a = torch.rand(int(count.sum()), generator=g)
    if binary:  # exact zeros of 1 - alpha: the case a division-based backward gets wrong
        a = (a > 0.5).float()
    a.requires_grad_()
    gT, gTf = torch.randn(a.shape[0], generator=g), torch.randn(5, generator=g)
    T1, F1 = comp.transmittance_packed(a, start, count)
    T0, F0 = comp.transmittance_packed_reference(a, start, count)
    assert torch.allclose(T1, T0, atol=1e-6) and torch.allclose(F1, F0, atol=1e-6)
    (g1,) = torch.autograd.grad((T1 * gT).sum() + (F1 * gTf).sum(), a)
    (g0,) = torch.autograd.grad((T0 * gT).sum() + (F0 * gTf).sum(), a)
    assert torch.allclose(g1, g0, atol=1e-5)


def test_scale_gradient_is_identity_forward_and_scales_backward():
    x = torch.tensor([1.0, 2.0, 3.0], requires_grad=True)
    y = comp.scale_gradient(x, torch.tensor([0.0, 0.25, 1.0]))
    assert torch.equal(y.detach(), x.detach())
    (y * torch.tensor([4.0, 4.0, 4.0])).sum().backward()
    assert torch.equal(x.grad, torch.tensor([0.0, 1.0, 4.0]))
    m = torch.ones(2, 3, requires_grad=True)
    comp.scale_gradient(m, torch.tensor([[0.5], [2.0]])).sum().backward()
    assert torch.equal(m.grad, torch.tensor([[0.5] * 3, [2.0] * 3]))
