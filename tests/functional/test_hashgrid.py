"""functional/hashgrid: the spatial hash, direct indexing, trilinear weights and lookup.

Expected values are computed by hand (Python ints for the hash) or from closed forms (a
trilinear interpolant reproduces any function in span{1, x, y, z, xy, yz, zx, xyz} exactly).
The native fused kernel (`_Trilerp`) is compared with the plain-torch reference in values and
in gradients, with and without hashing and with a row-sparse gradient sink.
"""

from __future__ import annotations

import pytest
import torch

from heritage_nerf.functional import hashgrid, native
from heritage_nerf.functional.rowgrad import RowGrad

MASK = 0xFFFFFFFF
needs_native = pytest.mark.skipif(not native.available(), reason="native kernels unavailable")


def py_hash(v, T):
    """Instant-NGP's hash with Python ints, wrapping each product to uint32."""
    x, y, z = v
    return (((x * 1) & MASK) ^ ((y * 2654435761) & MASK) ^ ((z * 805459861) & MASK)) % T


# ------------------------------------------------------------------ spatial hash and slots
def test_hash_hand_values():
    # (1, 2, 3): 2*2654435761 = 5308871522 wraps to 5308871522 - 2^32 = 1013904226;
    # 3*805459861 = 2416379583 fits in 32 bits; 1 ^ 1013904226 ^ 2416379583 = 2892625372.
    assert (2 * 2654435761) & MASK == 1013904226
    assert 1 ^ 1013904226 ^ 2416379583 == 2892625372
    v = torch.tensor([[1, 2, 3], [7, 5, 11], [0, 0, 0], [1, 0, 0]], dtype=torch.long)
    got = hashgrid.spatial_hash(v, 1000)
    assert got.tolist() == [2892625372 % 1000, 118268693 % 1000, 0, 1]
    got = hashgrid.spatial_hash(v, 1 << 19)
    assert got.tolist() == [2892625372 % (1 << 19), 118268693 % (1 << 19), 0, 1]


def test_hash_matches_python_ints_on_many_corners():
    g = torch.Generator().manual_seed(0)
    v = torch.randint(0, 4096, (500, 3), generator=g)
    for T in (97, 1000, 1 << 16, (1 << 19) + 7):
        got = hashgrid.spatial_hash(v, T)
        want = [py_hash(tuple(row), T) for row in v.tolist()]
        assert got.tolist() == want
        assert int(got.min()) >= 0 and int(got.max()) < T


def test_direct_indexing_when_grid_fits_is_a_bijection():
    N = 4
    M = N + 1
    r = torch.arange(M)
    v = torch.stack(torch.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    slots = hashgrid.corner_slots(v, M, M ** 3)
    # x + M (y + M z)
    want = v[:, 0] + M * v[:, 1] + M * M * v[:, 2]
    assert torch.equal(slots, want)
    assert torch.equal(slots.sort().values, torch.arange(M ** 3))  # one-to-one onto [0, T)
    # a bigger table still indexes directly
    assert torch.equal(hashgrid.corner_slots(v, M, M ** 3 + 50), want)
    # one slot short of the grid: the hash takes over
    assert torch.equal(hashgrid.corner_slots(v, M, M ** 3 - 1), hashgrid.spatial_hash(v, M ** 3 - 1))


# ------------------------------------------------------------------ trilinear weights
def test_trilinear_weights_corners_centre_and_hand_point():
    c = hashgrid.CORNERS
    assert c[4].tolist() == [1, 0, 0] and c[1].tolist() == [0, 0, 1]  # x is the slowest bit
    w = hashgrid.trilinear_weights(c.float())  # at each corner: one-hot on that corner
    assert torch.equal(w, torch.eye(8))
    w = hashgrid.trilinear_weights(torch.tensor([[0.5, 0.5, 0.5]]))
    assert torch.allclose(w, torch.full((1, 8), 0.125))
    w = hashgrid.trilinear_weights(torch.tensor([[0.25, 0.5, 1.0]]))[0]
    # z = 1: only corners with bz = 1 (k = 1, 3, 5, 7); x weights 0.75 / 0.25, y 0.5 / 0.5
    want = torch.tensor([0, 0.375, 0, 0.375, 0, 0.125, 0, 0.125])
    assert torch.allclose(w, want)
    g = torch.Generator().manual_seed(1)
    w = hashgrid.trilinear_weights(torch.rand(100, 3, generator=g))
    assert torch.allclose(w.sum(-1), torch.ones(100)) and bool((w >= 0).all())


# ------------------------------------------------------------------ interpolation
def _direct_table(N, fn, dtype):
    """Table with row slot(v) = fn(v) for every corner v (direct indexing)."""
    M = N + 1
    r = torch.arange(M)
    v = torch.stack(torch.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    table = torch.zeros(M ** 3, fn(v.to(dtype)).shape[-1], dtype=dtype)
    table[hashgrid.corner_slots(v, M, M ** 3)] = fn(v.to(dtype))
    return table


def _points(N, n, seed):
    g = torch.Generator().manual_seed(seed)
    cell = torch.randint(0, N, (n, 3), generator=g)
    frac = torch.rand(n, 3, generator=g)
    frac[:4] = torch.tensor([[0.0, 0, 0], [1, 1, 1], [0, 1, 0.5], [0.25, 0.5, 1.0]])
    cell[1] = N - 1  # the top corner of the grid
    return cell, frac


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_interpolate_reproduces_linear_and_trilinear_functions(dtype):
    N = 5
    A = torch.tensor([[1.0, -2.0, 0.5], [0.0, 3.0, -1.0]], dtype=dtype)
    b = torch.tensor([0.25, -4.0], dtype=dtype)
    lin = lambda x: x @ A.T + b  # noqa: E731
    tri = lambda x: (x[:, :1] * x[:, 1:2] * x[:, 2:] - 2 * x[:, :1] * x[:, 2:])  # noqa: E731
    cell, frac = _points(N, 200, 2)
    x = cell.to(dtype) + frac.to(dtype)
    tol = 1e-4 if dtype == torch.float32 else 1e-10
    for fn in (lin, tri):
        table = _direct_table(N, fn, dtype)
        for interp in (hashgrid.interpolate, hashgrid.interpolate_reference):
            out = interp(table, cell, frac.to(dtype), N)
            assert out.dtype == dtype
            assert torch.allclose(out, fn(x), atol=tol * max(1.0, float(fn(x).abs().max())), rtol=0)


def _compare_native(N, T, seed, F=5, n=300):
    g = torch.Generator().manual_seed(seed)
    table = torch.randn(T, F, generator=g)
    cell, frac = _points(N, n, seed)
    gout = torch.randn(n, F, generator=g)
    results = []
    for fn in (hashgrid.interpolate, hashgrid.interpolate_reference):
        t = table.clone().requires_grad_(True)
        f = frac.clone().requires_grad_(True)
        out = fn(t, cell, f, N)
        gt, gf = torch.autograd.grad(out, (t, f), gout)
        results.append((out, gt, gf))
    return results


@needs_native
@pytest.mark.parametrize("N,T", [(6, 7 ** 3), (6, 7 ** 3 + 11), (6, 37), (9, 101)])
def test_native_matches_reference_values_and_grads(N, T):
    (o1, gt1, gf1), (o2, gt2, gf2) = _compare_native(N, T, seed=N + T)
    assert torch.allclose(o1, o2, atol=1e-5, rtol=1e-5)
    assert torch.allclose(gt1, gt2, atol=1e-4, rtol=1e-5)
    assert torch.allclose(gf1, gf2, atol=1e-4, rtol=1e-5)
    assert float(gt2.abs().sum()) > 0 and float(gf2.abs().sum()) > 0


@needs_native
def test_interpolate_uses_native_path_on_cpu_float32():
    table = torch.randn(27, 2, requires_grad=True)
    out = hashgrid.interpolate(table, torch.zeros(3, 3, dtype=torch.long), torch.rand(3, 3), 2)
    assert "Trilerp" in out.grad_fn.name()


def test_hashing_with_small_table_collides_and_still_interpolates():
    # T < (N+1)^3 -> hashed: corners sharing a slot share a feature, exactly as the hash says.
    N, T = 3, 5
    table = torch.arange(T, dtype=torch.float64)[:, None] * 10.0
    cell = torch.tensor([[1, 2, 0]])
    frac = torch.tensor([[0.25, 0.5, 1.0]], dtype=torch.float64)
    w = [0, 0.375, 0, 0.375, 0, 0.125, 0, 0.125]
    want = sum(w[k] * 10.0 * py_hash((1 + (k >> 2 & 1), 2 + (k >> 1 & 1), 0 + (k & 1)), T) for k in range(8))
    got = hashgrid.interpolate_reference(table, cell, frac, N)
    assert abs(float(got) - want) < 1e-12
    got32 = hashgrid.interpolate(table.float(), cell, frac.float(), N)
    assert abs(float(got32) - want) < 1e-4


@pytest.mark.parametrize("path", ["interpolate", "interpolate_reference"])
@pytest.mark.parametrize("N,T", [(4, 125), (5, 29)])
def test_rowgrad_sink_matches_dense_grad(path, N, T):
    if path == "interpolate" and not native.available():
        pytest.skip("native kernels unavailable")
    g = torch.Generator().manual_seed(3 * N + T)
    F, n = 3, 40
    table = torch.randn(T, F, generator=g)
    cell, frac = _points(N, n, 7)
    gout = torch.randn(n, F, generator=g)
    dense = table.clone().requires_grad_(True)
    (want,) = torch.autograd.grad(hashgrid.interpolate_reference(dense, cell, frac, N), dense, gout)

    param = table.clone().requires_grad_(True)
    sink = RowGrad(param)
    f = frac.clone().requires_grad_(True)
    out = getattr(hashgrid, path)(param, cell, f, N, sink)
    assert torch.allclose(out, hashgrid.interpolate_reference(table, cell, frac, N), atol=1e-5)
    out.backward(gout)
    assert param.grad is None  # the table's gradient went to the sink
    assert torch.allclose(sink.grad, want, atol=1e-5, rtol=1e-5)
    assert f.grad is not None and float(f.grad.abs().sum()) > 0
    corners = cell[:, None, :] + hashgrid.CORNERS[None]
    used = set(hashgrid.corner_slots(corners, N + 1, T).reshape(-1).tolist())
    assert set(sink.rows().tolist()) == used
    # a second backward accumulates
    out2 = getattr(hashgrid, path)(param, cell, frac, N, sink)
    out2.backward(gout)
    assert torch.allclose(sink.grad, 2 * want, atol=1e-5, rtol=1e-5)
