"""functional/losses: hand values of the training losses."""

from __future__ import annotations

import pytest
import torch

from heritage_nerf.functional import losses


def test_offset_penalty_hand_values():
    o = torch.tensor([[0.1, -0.2, 0.0], [0.6, -0.7, 0.5]], dtype=torch.float64, requires_grad=True)
    # |o| = .1 .2 0 .6 .7 .5; weights .01 .01 .01 1000 1000 .01 (0.5 is still inside)
    want = (0.001 + 0.002 + 0.0 + 600 + 700 + 0.005) / 6
    p = losses.offset_penalty(o)
    assert abs(float(p.detach()) - want) < 1e-9
    (g,) = torch.autograd.grad(p, o)
    want_g = torch.tensor([[0.01, -0.01, 0.0], [1000, -1000, 0.01]], dtype=torch.float64) / 6
    assert torch.allclose(g, want_g)


def test_offset_penalty_inside_only_and_custom_weights():
    o = torch.full((4, 3), -0.25)
    assert torch.allclose(losses.offset_penalty(o), torch.tensor(0.0025))
    o = torch.tensor([[0.3, 0.0, 0.0]])
    assert torch.allclose(losses.offset_penalty(o, inside=1.0, outside=10.0, limit=0.2), torch.tensor(1.0))
    assert torch.allclose(losses.offset_penalty(o, inside=1.0, outside=10.0, limit=0.4), torch.tensor(0.1))


def test_offset_penalty_empty():
    o = torch.zeros(0, 3, requires_grad=True)
    p = losses.offset_penalty(o)
    assert float(p.detach()) == 0.0 and p.requires_grad


def test_depth_loss_masks_invalid_rays():
    pred = torch.tensor([1.0, 2.0, 3.0, 4.0], requires_grad=True)
    target = torch.tensor([1.0, 1e6, 5.0, -7.0])
    valid = torch.tensor([True, False, True, False])
    d = losses.depth_loss(pred, target, valid)
    assert torch.allclose(d, torch.tensor(2.0))  # (0^2 + 2^2) / 2
    (g,) = torch.autograd.grad(d, pred)
    assert torch.allclose(g, torch.tensor([0.0, 0.0, -2.0, 0.0]))  # 2 (3 - 5) / 2


def test_depth_loss_without_valid_rays_is_zero_and_differentiable():
    pred = torch.tensor([1.0, 2.0], requires_grad=True)
    d = losses.depth_loss(pred, torch.tensor([5.0, 5.0]), torch.zeros(2, dtype=torch.bool))
    assert float(d.detach()) == 0.0
    (g,) = torch.autograd.grad(d, pred)
    assert torch.equal(g, torch.zeros(2))


def test_rgb_and_sparsity_losses():
    pred = torch.tensor([[0.0, 0.5, 1.0], [1.0, 1.0, 1.0]])
    target = torch.tensor([[0.0, 0.0, 0.0], [1.0, 0.0, 1.0]])
    assert torch.allclose(losses.rgb_loss(pred, target), torch.tensor((0.25 + 1 + 1) / 6))
    assert torch.allclose(losses.sparsity_loss(torch.tensor([0.1, 0.3, 0.8])), torch.tensor(0.4))
    assert float(losses.sparsity_loss(torch.zeros(0))) == 0.0
    assert float(losses.rgb_loss(pred, pred)) == 0.0


def test_offset_penalty_just_beyond_the_limit_jumps():
    inside = losses.offset_penalty(torch.tensor([[0.5, 0.0, 0.0]]))
    outside = losses.offset_penalty(torch.tensor([[0.5001, 0.0, 0.0]]))
    assert torch.allclose(inside, torch.tensor(0.005 / 3))
    assert torch.allclose(outside, torch.tensor(1000 * 0.5001 / 3))
    # negative offsets are penalised by magnitude too
    assert torch.allclose(losses.offset_penalty(torch.tensor([[-0.7, 0.0, 0.0]])), torch.tensor(700 / 3))


def test_offset_penalty_gradient_step_pulls_offsets_inwards():
    o = torch.tensor([[0.8, -0.9, 0.2]], requires_grad=True)
    (g,) = torch.autograd.grad(losses.offset_penalty(o), o)
    stepped = o.detach() - 1e-4 * g
    assert bool((stepped.abs() < o.detach().abs()).all())
    assert float(g[0, 0]) > 100 * float(g[0, 2])  # the outer weight dominates


def test_rgb_loss_gradient_hand_value():
    pred = torch.tensor([[0.5, 0.5, 0.5]], requires_grad=True)
    (g,) = torch.autograd.grad(losses.rgb_loss(pred, torch.tensor([[1.0, 0.5, 0.0]])), pred)
    assert torch.allclose(g, torch.tensor([[-1.0, 0.0, 1.0]]) / 3)  # 2 (pred - target) / 3


def test_depth_loss_all_valid_is_the_mean_squared_error():
    pred, target = torch.tensor([1.0, 2.0, 4.0]), torch.tensor([0.0, 2.0, 2.0])
    assert torch.allclose(losses.depth_loss(pred, target, torch.ones(3, dtype=torch.bool)), torch.tensor(5 / 3))


def test_sparsity_loss_gradient_is_sign_over_count():
    a = torch.tensor([0.2, 0.0, 0.9, 0.4], requires_grad=True)
    (g,) = torch.autograd.grad(losses.sparsity_loss(a), a)
    assert torch.allclose(g, torch.tensor([0.25, 0.0, 0.25, 0.25]))


def test_offset_penalty_is_a_mean_over_all_components():
    one = torch.tensor([[0.1, 0.2, 0.3]])
    many = one.repeat(50, 1)
    assert torch.allclose(losses.offset_penalty(many), losses.offset_penalty(one))
    assert torch.allclose(losses.offset_penalty(one), torch.tensor(0.01 * 0.6 / 3))


def test_binarization_loss_hand_values():
    # ray 0: hits 0.5 (T 1) then 0.9 (T 0.5); ray 1: 0.0 (T 1) and a hidden 0.5 (T 0)
    alpha = torch.tensor([0.5, 0.9, 0.0, 0.5], requires_grad=True)
    T = torch.tensor([1.0, 0.5, 1.0, 0.0])
    b = losses.binarization_loss(alpha, T, 2)
    want = (1.0 * 0.25 + 0.5 * 0.09 + 0.0 + 0.0) / 2
    assert abs(float(b.detach()) - want) < 1e-7
    (g,) = torch.autograd.grad(b, alpha)
    # d/dα T α(1-α) = T (1 - 2α), over 2 rays; the hidden hit gets nothing, 0.5 is a stationary point
    assert torch.allclose(g, torch.tensor([0.0, 0.5 * (1 - 1.8), 1.0, 0.0]) / 2)


def test_binarization_loss_zero_for_binary_opacities_and_empty():
    alpha = torch.tensor([0.0, 1.0, 1.0])
    assert float(losses.binarization_loss(alpha, torch.ones(3), 3)) == 0.0
    e = torch.zeros(0, requires_grad=True)
    out = losses.binarization_loss(e, torch.zeros(0), 4)
    assert float(out.detach()) == 0.0 and out.requires_grad


def test_depth_loss_weighted_by_confidence():
    pred = torch.tensor([1.0, 2.0, 3.0, 4.0])
    target = torch.tensor([2.0, 2.0, 1.0, 0.0])  # errors 1, 0, 2, (invalid)
    valid = target > 0
    w = torch.tensor([1.0, 0.5, 0.25, 1.0])
    # (1*1 + 0.5*0 + 0.25*4) / (1 + 0.5 + 0.25)
    assert losses.depth_loss(pred, target, valid, w).item() == pytest.approx(2.0 / 1.75)
    assert losses.depth_loss(pred, target, valid).item() == pytest.approx(5.0 / 3)
    assert losses.depth_loss(pred, target, valid, torch.zeros(4)).item() == 0.0


def test_distortion_loss_by_hand():
    from heritage_nerf.functional.losses import distortion_loss

    # ray 0: weights 0.5, 0.5 at s = 0, 2 -> 2 * 0.25 * 2 = 1.0; ray 1: one hit -> 0
    w = torch.tensor([0.5, 0.5, 0.9], requires_grad=True)
    s = torch.tensor([0.0, 2.0, 1.0])
    ray = torch.tensor([0, 0, 1])
    loss = distortion_loss(w, s, ray, n_rays=2)
    assert float(loss) == pytest.approx(0.5)
    loss.backward()
    # d/dw0 of (2 w0 w1 * 2) / 2 = 2 w1 = 1.0
    assert w.grad.tolist() == pytest.approx([1.0, 1.0, 0.0])
    # three hits on one ray, against the double sum
    w3 = torch.tensor([0.2, 0.3, 0.4])
    s3 = torch.tensor([0.1, 0.5, 1.5])
    want = sum(float(w3[i] * w3[j] * (s3[i] - s3[j]).abs()) for i in range(3) for j in range(3))
    assert float(distortion_loss(w3, s3, torch.zeros(3, dtype=torch.long), 1)) == pytest.approx(want)
