"""Multi-resolution hash encoding: level layout by hand, compiled path against plain torch."""

import pytest
import torch

from heritage_nerf.functional import multires, native
from heritage_nerf.functional.rowgrad import RowGrad


def test_levels_by_hand():
    lv = multires.levels(3, 2, base=4, finest=16, log2_size=6)  # T = 64 rows per level at most
    assert lv.res == (4, 8, 16)  # growth 2
    assert lv.size == (64, 64, 64)  # 5^3 = 125 > 64: every level hashed
    assert lv.off == (0, 64, 128) and lv.rows == 192 and lv.dim == 6
    lv = multires.levels(2, 4, base=2, finest=4, log2_size=6)
    assert lv.res == (2, 4) and lv.size == (27, 64) and lv.direct(0) and not lv.direct(1)


def test_corner_of_a_direct_level_is_its_row():
    lv = multires.levels(1, 1, base=2, finest=2, log2_size=10)  # 3^3 = 27 direct rows
    table = torch.arange(27, dtype=torch.float32)[:, None]
    # the point (0.5, 0, 0) lies on corner (1, 0, 0): row 1; (1, 1, 1) is corner (2, 2, 2): row 26
    x = torch.tensor([[0.5, 0.0, 0.0], [1.0, 1.0, 1.0], [0.25, 0.0, 0.0]])
    got = multires.encode_reference(table, x, lv)
    assert got[:, 0].tolist() == pytest.approx([1.0, 26.0, 0.5])


@pytest.mark.skipif(not native.available(), reason="no C compiler: the compiled path is not built")
def test_native_matches_reference_values_and_gradients():
    torch.manual_seed(0)
    lv = multires.levels(6, 2, base=4, finest=200, log2_size=12)
    table = torch.randn(lv.rows, 2)
    x = torch.rand(3000, 3) * 1.1 - 0.05  # a few points outside the cube: clamped alike
    ref = multires.encode_reference(table, x, lv)
    got = multires.encode(table, x, lv)
    assert torch.allclose(ref, got, atol=1e-5)
    g = torch.randn_like(ref)
    t1 = table.clone().requires_grad_(True)
    multires.encode_reference(t1, x, lv).backward(g)
    sink = RowGrad(table)
    t2 = table.clone().requires_grad_(True)
    multires.encode(t2, x, lv, sink).backward(g)
    assert torch.allclose(t1.grad, sink.grad, atol=1e-4)
    assert bool((sink.touched.bool() | ~(t1.grad.abs().sum(1) > 0)).all())  # every row with gradient is marked
    t3 = table.clone().requires_grad_(True)
    multires.encode(t3, x, lv).backward(g)  # no sink: a dense gradient
    assert torch.allclose(t1.grad, t3.grad, atol=1e-4)


@pytest.mark.skipif(not native.available(), reason="no C compiler: the compiled path is not built")
def test_point_gradients_native_match_reference():
    """The points' gradient (camera-pose refinement): native = autograd of the reference."""
    torch.manual_seed(1)
    lv = multires.levels(4, 2, base=4, finest=64, log2_size=10)
    table = torch.randn(lv.rows, 2)
    x = torch.rand(500, 3) * 0.98 + 0.01
    g = torch.randn(500, lv.dim)
    grads = []
    for fn in (multires.encode_reference, multires.encode):
        p = x.clone().requires_grad_(True)
        (gp,) = torch.autograd.grad((fn(table, p, lv) * g).sum(), p)
        grads.append(gp)
    assert float(grads[0].abs().sum()) > 0
    assert torch.allclose(grads[0], grads[1], atol=1e-3, rtol=1e-3), (grads[0] - grads[1]).abs().max()


def test_point_gradient_hand_case():
    """One level of 2 cells, one feature, direct rows: the encoding is trilinear in the corner
    values; with value = x-index of the corner (0, 1, 2) it is 2 x, so d/dx = 2, d/dy = d/dz = 0."""
    lv = multires.levels(1, 1, base=2, finest=2, log2_size=10)
    rows = torch.arange(27)
    table = (rows % 3).float()[:, None]  # slot = vx + 3 (vy + 3 vz): vx = slot mod 3
    p = torch.tensor([[0.3, 0.6, 0.2]], requires_grad=True)
    for fn in (multires.encode_reference, multires.encode):
        out = fn(table, p, lv)
        assert float(out.detach()) == pytest.approx(0.6)
        (gp,) = torch.autograd.grad(out.sum(), p)
        assert gp[0].tolist() == pytest.approx([2.0, 0.0, 0.0], abs=1e-5)
