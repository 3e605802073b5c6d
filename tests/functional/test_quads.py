"""functional/quads: ray / triangle maths, quad coordinates, and the exact search of `trace`.

The search is checked against a brute force written here: every triangle of every valid quad
of all three axes, Möller–Trumbore in float64, hits kept for t in [t_near, t_far). Hits whose
barycentric margin, t-range margin or cell-boundary distance is below 1e-4 are "ambiguous"
(float32 may legitimately decide either way) and only those are exempt from the comparison.
"""

from __future__ import annotations

import functools

import pytest
import torch

from heritage_nerf.functional import native, quads
from heritage_nerf.functional.rays import ray_box

AMB = 1e-4
PATHS = [pytest.param(True, id="native", marks=pytest.mark.skipif(
    not native.available(), reason="native kernels unavailable")), pytest.param(False, id="reference")]


# ------------------------------------------------------------------ hand cases
def test_ray_triangle_hand_case():
    p0, p1, p2 = torch.tensor([[0.0, 0, 0]]), torch.tensor([[1.0, 0, 0]]), torch.tensor([[0.0, 1, 0]])
    o = torch.tensor([[0.25, 0.5, 2.0]], requires_grad=True)
    t, b1, b2 = quads.ray_triangle(o, torch.tensor([[0.0, 0, -1]]), p0, p1, p2)
    assert torch.allclose(t, torch.tensor([2.0])) and torch.allclose(b1, torch.tensor([0.25]))
    assert torch.allclose(b2, torch.tensor([0.5]))
    (g,) = torch.autograd.grad(t.sum(), o)  # t = o_z for this ray
    assert torch.allclose(g, torch.tensor([[0.0, 0, 1]]))
    # t is in units of |d|
    t, _, _ = quads.ray_triangle(o.detach(), torch.tensor([[0.0, 0, -2]]), p0, p1, p2)
    assert torch.allclose(t, torch.tensor([1.0]))
    # outside the triangle: the barycentrics say so (b1 + b2 > 1)
    t, b1, b2 = quads.ray_triangle(torch.tensor([[0.9, 0.9, 1.0]]), torch.tensor([[0.0, 0, -1]]), p0, p1, p2)
    assert torch.allclose(t, torch.tensor([1.0])) and float(b1 + b2) > 1
    # lifting the triangle by h shortens t by h
    shift = torch.zeros(1, 3, requires_grad=True)
    t, _, _ = quads.ray_triangle(o.detach(), torch.tensor([[0.0, 0, -1]]), p0 + shift, p1 + shift, p2 + shift)
    (g,) = torch.autograd.grad(t.sum(), shift)
    assert torch.allclose(g, torch.tensor([[0.0, 0, -1]]))


def test_ray_triangle_parallel_is_inf():
    p0, p1, p2 = torch.tensor([[0.0, 0, 0]]), torch.tensor([[1.0, 0, 0]]), torch.tensor([[0.0, 1, 0]])
    t, _, _ = quads.ray_triangle(torch.tensor([[0.0, 0, 1.0]]), torch.tensor([[1.0, 1.0, 0]]), p0, p1, p2)
    assert torch.isinf(t).all() and bool((t > 0).all())


def test_quad_st_and_quad_point_round_trip():
    unit = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]])
    s, t = torch.tensor([0.3, 0.8]), torch.tensor([0.6, 0.1])
    want = torch.tensor([[0.3, 0.6, 0], [0.8, 0.1, 0]])  # the unit square: (s, t, 0) on both triangles
    assert torch.allclose(quads.quad_point(unit.expand(2, 4, 3), s, t), want)
    g = torch.Generator().manual_seed(0)
    M = 200
    corners = torch.rand(M, 4, 3, generator=g, dtype=torch.float64) * 2  # non-planar quads
    b = torch.rand(M, 2, generator=g, dtype=torch.float64)
    b = torch.where(b.sum(1, keepdim=True) > 1, 1 - b, b)  # inside the triangle
    b1, b2 = b[:, 0], b[:, 1]
    tri = torch.arange(M) % 2
    v00, v10, v11, v01 = corners.unbind(1)
    pa = torch.where(tri[:, None].bool(), v11, v10)
    pb = torch.where(tri[:, None].bool(), v01, v11)
    p = v00 + b1[:, None] * (pa - v00) + b2[:, None] * (pb - v00)
    s, t = quads.quad_st(tri, b1, b2)
    assert bool(((s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)).all())
    assert bool((s[tri == 0] >= t[tri == 0]).all()) and bool((s[tri == 1] <= t[tri == 1]).all())
    assert torch.allclose(quads.quad_point(corners, s, t), p, atol=1e-12)


def test_quad_corner_cells_hand_ids():
    N = 4  # flat(i, j, k) = 16 i + 4 j + k
    ids = torch.tensor([
        0 * 64 + 24,   # axis x, c = (1, 2, 0): u = y, v = z
        1 * 64 + 6,    # axis y, c = (0, 1, 2): u = z, v = x
        2 * 64 + 35,   # axis z, c = (2, 0, 3): u = x, v = y
    ])
    want = [[24, 28, 29, 25],   # (1,2,0) (1,3,0) (1,3,1) (1,2,1)
            [6, 7, 23, 22],     # (0,1,2) (0,1,3) (1,1,3) (1,1,2)
            [35, 51, 55, 39]]   # (2,0,3) (3,0,3) (3,1,3) (2,1,3)
    assert quads.quad_corner_cells(ids, N).tolist() == want
    tri = quads.triangle_corner_cells(torch.stack([2 * ids, 2 * ids + 1], 1).reshape(-1), N)
    assert tri.tolist() == [[24, 28, 29], [24, 29, 25], [6, 7, 23], [6, 23, 22], [35, 51, 55], [35, 55, 39]]
    ijk = torch.tensor([[1, 2, 3], [3, 0, 2]])
    assert torch.equal(quads.unflatten_index(quads.flat_index(ijk, N), N), ijk)


# ------------------------------------------------------------------ brute force
def all_triangles(N, verts):
    """Every valid quad of every axis: ``(qt [Q2], p0, p1, p2 [Q2, 3])`` in float64."""
    qts = []
    for a in range(3):
        u, v = (a + 1) % 3, (a + 2) % 3
        r = torch.arange(N)
        c = torch.stack(torch.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
        c = c[(c[:, u] <= N - 2) & (c[:, v] <= N - 2)]
        q = a * N ** 3 + (c[:, 0] * N + c[:, 1]) * N + c[:, 2]
        qts += [2 * q, 2 * q + 1]
    qt = torch.cat(qts)
    cells = quads.triangle_corner_cells(qt, N)
    p = verts.double()[cells]
    return qt, p[:, 0], p[:, 1], p[:, 2]


def brute_force(o, d, tn, tf, N, verts, occ=None):
    """Per ray: ``{qt: t}`` of definite hits and the set of ambiguous qt."""
    qt, p0, p1, p2 = all_triangles(N, verts)
    o, d = o.double()[:, None], d.double()[:, None]
    e1, e2 = (p1 - p0)[None], (p2 - p0)[None]
    pv = torch.cross(d.expand(-1, e2.shape[1], -1), e2.expand(d.shape[0], -1, -1), dim=-1)
    det = (e1 * pv).sum(-1)
    inv = 1 / det
    s = o - p0[None]
    b1 = (s * pv).sum(-1) * inv
    q = torch.cross(s, e1.expand_as(s), dim=-1)
    b2 = (d * q).sum(-1) * inv
    t = (e2 * q).sum(-1) * inv
    margin = torch.minimum(torch.minimum(b1, b2), 1 - b1 - b2)
    tn, tf = tn.double()[:, None], tf.double()[:, None]
    tmargin = torch.minimum(t - tn, tf - t)
    amb = ((margin.abs() < AMB) & (tmargin > -AMB)) | ((tmargin.abs() < AMB) & (margin > -AMB))
    sure = (margin >= AMB) & (tmargin >= AMB)
    x = o + t[..., None] * d
    near_face = (((x - x.floor()) < AMB) | ((x - x.floor()) > 1 - AMB)).any(-1)
    if occ is not None:  # the hit counts iff the cell holding its point is occupied
        cell = x.floor().long().clamp(0, N - 1)
        amb |= sure & near_face
        sure &= ~near_face & occ[quads.flat_index(cell, N)]
    out = []
    for r in range(o.shape[0]):
        hit = {int(qt[i]): (float(t[r, i]), None if near_face[r, i] else x[r, i].floor().long().tolist())
               for i in sure[r].nonzero()[:, 0]}
        out.append((hit, {int(qt[i]) for i in (amb[r] & ~sure[r]).nonzero()[:, 0]}))
    return out


def random_rays(N, R, seed):
    g = torch.Generator().manual_seed(seed)
    inside = torch.rand(R, 3, generator=g) * (N - 1) + 0.5
    d = torch.randn(R, 3, generator=g)
    d = d / d.norm(dim=-1, keepdim=True) * (0.5 + 1.5 * torch.rand(R, 1, generator=g))  # any length
    o = inside - 2 * N * d / d.norm(dim=-1, keepdim=True) * (torch.arange(R)[:, None] % 2)  # half start inside
    o[-2:] = torch.tensor([[-3.0, -3.0, -3.0], [N + 2.0, 0.5, 0.5]])  # two rays that miss the box
    d[-2:] = torch.tensor([[-1.0, 0.2, 0.1], [1.0, 0.0, 0.3]])
    tn, tf = ray_box(o, d, torch.zeros(3), torch.full((3,), float(N)))
    return o, d, tn, tf


def axis_rays(N, R, seed):
    """Rays along +-x, +-y, +-z (and some with one zero component), a quarter starting outside."""
    g = torch.Generator().manual_seed(seed)
    o = torch.rand(R, 3, generator=g) * (N - 1) + 0.5
    d = torch.zeros(R, 3)
    d[torch.arange(R), torch.arange(R) % 3] = 1 - 2 * (torch.arange(R) % 2).float()
    d[R // 2:, 1] += 0.5
    o[::4] -= 3 * N * d[::4] / d[::4].norm(dim=-1, keepdim=True)
    o[-2:] = torch.tensor([[-1.0, 1.5, 1.5], [1.5, N + 1.0, 1.5]])  # two rays that miss the box
    d[-2:] = torch.tensor([[-1.0, 0, 0], [0, 1.0, 0]])
    tn, tf = ray_box(o, d, torch.zeros(3), torch.full((3,), float(N)))
    return o, d, tn, tf


def random_offsets(N, seed):
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(N ** 3, 3, generator=g) * 2 - 1) * 0.45


@functools.lru_cache(maxsize=None)
def scene(N, seed, partial, axis=False):
    """Rays, offsets, occupancy and the brute-force answer (shared by the native / reference runs)."""
    o, d, tn, tf = (axis_rays if axis else random_rays)(N, 48, seed)
    off = random_offsets(N, seed + 100)
    occ = None
    if partial:
        occ = torch.rand(N ** 3, generator=torch.Generator().manual_seed(seed)) < 0.5
    verts = quads.vertex_positions(off, quads.cell_centres(N))
    return o, d, tn, tf, off, occ, brute_force(o, d, tn, tf, N, verts, occ)


def check_trace(N, seed, use_native, partial=False, axis=False):
    o, d, tn, tf, off, occ, expected = scene(N, seed, partial, axis)
    R = o.shape[0]
    occupancy = torch.ones(N ** 3, dtype=torch.bool) if occ is None else occ
    qt, cell, t, valid, over = quads.trace(o, d, tn, tf, off, occupancy, N, use_native=use_native)
    assert over == 0
    total = 0
    for r, (hits, amb) in enumerate(expected):
        k = int(valid[r].sum())
        assert bool(valid[r, :k].all())  # valid entries come first
        found = qt[r, :k].tolist()
        assert len(found) == len(set(found)), f"ray {r}: a hit reported twice"
        assert bool((t[r, :k].diff() >= 0).all()), f"ray {r}: hits not sorted by t"
        assert set(hits) <= set(found), f"ray {r}: missed {sorted(set(hits) - set(found))}"
        extra = set(found) - set(hits) - amb
        assert not extra, f"ray {r}: spurious hits {sorted(extra)}"
        for j, q in enumerate(found):
            if q in hits:
                assert abs(float(t[r, j]) - hits[q][0]) < 1e-4
                if hits[q][1] is not None:  # the cell holding the hit point
                    assert quads.unflatten_index(cell[r, j], N).tolist() == hits[q][1]
        total += len(hits)
    assert total > R  # the test really exercised hits
    assert sum(len(h) for h, _ in expected[-2:]) == 0 and not bool(valid[-2:].any())
    return total


@pytest.mark.parametrize("use_native", PATHS)
@pytest.mark.parametrize("N", [6, 8, 10])
def test_trace_finds_exactly_the_brute_force_hits(N, use_native):
    check_trace(N, seed=N, use_native=use_native)


@pytest.mark.parametrize("use_native", PATHS)
@pytest.mark.parametrize("partial", [False, True])
def test_trace_axis_aligned_rays(partial, use_native):
    check_trace(8, seed=3, use_native=use_native, partial=partial, axis=True)


@pytest.mark.parametrize("use_native", PATHS)
@pytest.mark.parametrize("N", [7, 9])
def test_trace_with_partial_occupancy(N, use_native):
    check_trace(N, seed=N + 1, use_native=use_native, partial=True)
    # an empty grid gives nothing
    o, d, tn, tf = random_rays(N, 8, 0)
    _, _, _, valid, over = quads.trace(o, d, tn, tf, random_offsets(N, 0), torch.zeros(N ** 3, dtype=torch.bool),
                                       N, use_native=use_native)
    assert not bool(valid.any()) and over == 0


@pytest.mark.skipif(not native.available(), reason="native kernels unavailable")
def test_trace_native_and_reference_agree():
    N = 8
    o, d, tn, tf = random_rays(N, 64, 5)
    off = random_offsets(N, 5)
    occ = torch.ones(N ** 3, dtype=torch.bool)
    a = quads.trace(o, d, tn, tf, off, occ, N, use_native=True)
    b = quads.trace(o, d, tn, tf, off, occ, N, use_native=False)
    assert torch.equal(a[3], b[3])
    assert torch.equal(a[0][a[3]], b[0][b[3]]) and torch.equal(a[1][a[3]], b[1][b[3]])
    assert torch.allclose(a[2], b[2], atol=1e-5)


# Regression: the native kernel once dropped a nearer hit of the last cell once the row was full.
CAP_PATHS = [pytest.param(True, id="native", marks=[
    pytest.mark.skipif(not native.available(), reason="native kernels unavailable")]),
    pytest.param(False, id="reference")]


@pytest.mark.parametrize("use_native", CAP_PATHS)
def test_trace_cap_hand_case_keeps_nearest(use_native):
    # N = 3, zero offsets: the quads are the planes x, y, z = 1.5 (between cell centres). The ray
    # o = (1.2, 1.3, 1.4), d = (1, 1, 1) starts in the centre cell (1, 1, 1) (the only occupied
    # one) and crosses z = 1.5 at t = 0.1 (qt 111: axis z, corner cell (0, 0, 1), T1),
    # y = 1.5 at t = 0.2 (qt 63) and x = 1.5 at t = 0.3 (qt 27), all before leaving the cell.
    N = 3
    occ = torch.zeros(N ** 3, dtype=torch.bool)
    occ[13] = True
    args = (torch.tensor([[1.2, 1.3, 1.4]]), torch.tensor([[1.0, 1.0, 1.0]]), torch.zeros(1),
            torch.full((1,), 5.0), torch.zeros(N ** 3, 3), occ, N)
    qt, cell, t, valid, over = quads.trace(*args, use_native=use_native)
    assert qt[0].tolist() == [111, 63, 27] and over == 0
    assert torch.allclose(t[0], torch.tensor([0.1, 0.2, 0.3])) and cell[0].tolist() == [13] * 3
    for cap in (1, 2):
        qc, _, tc, vc, overc = quads.trace(*args, cap=cap, use_native=use_native)
        assert overc == 1 and int(vc.sum()) == cap
        assert qc[0].tolist() == [111, 63][:cap]


@pytest.mark.parametrize("use_native", CAP_PATHS)
def test_trace_cap_keeps_nearest_and_counts_overflow(use_native):
    N, cap = 8, 5
    o, d, tn, tf = random_rays(N, 48, 11)
    off = random_offsets(N, 11)
    occ = torch.ones(N ** 3, dtype=torch.bool)
    qt, _, t, valid, over = quads.trace(o, d, tn, tf, off, occ, N, use_native=use_native)
    qc, _, tc, vc, overc = quads.trace(o, d, tn, tf, off, occ, N, cap=cap, use_native=use_native)
    count = valid.sum(1)
    assert over == 0 and overc == int((count > cap).sum()) > 0
    assert vc.shape[1] == cap and torch.equal(vc.sum(1), count.clamp(max=cap))
    for r in range(o.shape[0]):
        k = int(vc[r].sum())
        assert qc[r, :k].tolist() == qt[r, :k].tolist(), f"ray {r}: cap did not keep the nearest hits"
        assert torch.allclose(tc[r, :k], t[r, :k])


@pytest.mark.skipif(not native.available(), reason="native kernels unavailable")
def test_hit_geometry_native_matches_reference_values_and_offset_gradients():
    torch.manual_seed(5)
    N = 8
    off = ((torch.rand(N ** 3, 3) - 0.5) * 0.8).requires_grad_(True)
    o = torch.rand(64, 3) * N * 3 - N
    d = torch.rand(64, 3) * N - o
    d = d / d.norm(dim=1, keepdim=True)
    tn, tf = ray_box(o, d, torch.zeros(3), torch.full((3,), float(N)))
    qt, cell, _, valid, _ = quads.trace(o, d, tn, tf, off.detach(), torch.ones(N ** 3, dtype=torch.bool), N)
    r, k = valid.nonzero(as_tuple=True)
    args = (qt[r, k], cell[r, k], r, o, d)
    assert args[0].numel() > 50
    fast = quads.hit_geometry(*args, off, N)
    ref = quads.hit_geometry_reference(*args, off, N)
    for a, b in zip(fast, ref):
        assert torch.allclose(a, b, atol=2e-5), (a - b).abs().max()
    g_t, g_f = torch.randn_like(ref[0]), torch.randn_like(ref[3])
    ga = torch.autograd.grad((fast[0] * g_t).sum() + (fast[3] * g_f).sum(), off)[0]
    gb = torch.autograd.grad((ref[0] * g_t).sum() + (ref[3] * g_f).sum(), off)[0]
    assert float(gb.abs().sum()) > 0
    assert torch.allclose(ga, gb, atol=1e-4, rtol=1e-3), (ga - gb).abs().max()


@pytest.mark.skipif(not native.available(), reason="native kernels unavailable")
def test_hit_geometry_ray_gradients_match_reference():
    """The rays' gradient (camera-pose refinement): native = plain-torch autograd."""
    torch.manual_seed(6)
    N = 8
    off = (torch.rand(N ** 3, 3) - 0.5) * 0.8
    o = torch.rand(64, 3) * N * 3 - N
    d = torch.rand(64, 3) * N - o
    d = d / d.norm(dim=1, keepdim=True)
    tn, tf = ray_box(o, d, torch.zeros(3), torch.full((3,), float(N)))
    qt, cell, _, valid, _ = quads.trace(o, d, tn, tf, off, torch.ones(N ** 3, dtype=torch.bool), N)
    r, k = valid.nonzero(as_tuple=True)
    grads = []
    for fn in (quads.hit_geometry, quads.hit_geometry_reference):
        og, dg = o.clone().requires_grad_(True), d.clone().requires_grad_(True)
        t, _, _, frac = fn(qt[r, k], cell[r, k], r, og, dg, off, N)
        g_t = torch.linspace(-1, 1, t.shape[0])
        g_f = torch.stack([g_t.flip(0), g_t * 0.5, -g_t], 1)
        grads.append(torch.autograd.grad((t * g_t).sum() + (frac * g_f).sum(), (og, dg)))
    for a, b in zip(*grads):
        assert float(b.abs().sum()) > 0
        assert torch.allclose(a, b, atol=1e-3, rtol=1e-3), (a - b).abs().max()


def test_hit_geometry_ray_gradient_hand_case():
    """A ray along z onto the flat quad z = 1.5 of cell row 1: t = 1.5 - o_z, so dt/do = (0, 0, -1);
    the hit's x, y follow the origin's (dfrac/do_x = e_x) and its z stays on the plane."""
    N = 4
    off = torch.zeros(N ** 3, 3)
    ijk = torch.tensor([[1, 1, 1]])
    quad = 2 * N ** 3 + quads.flat_index(ijk, N)  # axis 2: the quad joining cells (1,1,1) (2,1,1) (2,2,1) (1,2,1)
    qt = quad * 2  # its first triangle (V00 V10 V11)
    o = torch.tensor([[1.9, 1.6, 0.0]], requires_grad=True)
    d = torch.tensor([[0.0, 0.0, 1.0]], requires_grad=True)
    cell = quads.flat_index(torch.tensor([[1, 1, 1]]), N)
    t, b1, b2, frac = quads.hit_geometry(qt, cell, torch.zeros(1, dtype=torch.long), o, d, off, N)
    assert float(t.detach()) == pytest.approx(1.5)
    (g_o,) = torch.autograd.grad(t.sum(), o, retain_graph=True)
    assert g_o[0].tolist() == pytest.approx([0.0, 0.0, -1.0])
    (g_o,) = torch.autograd.grad(frac[:, 0].sum(), o, retain_graph=True)
    assert g_o[0].tolist() == pytest.approx([1.0, 0.0, 0.0])
    (g_o,) = torch.autograd.grad(frac[:, 2].sum(), o)
    assert g_o[0].tolist() == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)


@pytest.mark.skipif(not native.available(), reason="native kernels unavailable")
@pytest.mark.parametrize("N", [16, 20])
def test_macro_block_skipping_finds_the_same_hits(N):
    """Jumping over empty blocks must not change the hits (sparse clusters of occupied cells)."""
    torch.manual_seed(N)
    off = (torch.rand(N ** 3, 3) - 0.5) * 0.9
    occ = torch.zeros(N, N, N, dtype=torch.bool)
    occ[2:5, 3:9, 1:4] = True
    occ[10:12, 10:16, 12:14] = True
    occ[torch.rand(N, N, N) < 0.01] = True
    occ = occ.reshape(-1)
    o = torch.rand(400, 3) * N * 3 - N
    d = torch.rand(400, 3) * N - o
    d = d / d.norm(dim=1, keepdim=True)
    tn, tf = ray_box(o, d, torch.zeros(3), torch.full((3,), float(N)))
    macro = quads.macro_occupancy(occ, N, quads.macro_block(N))
    assert 0 < int(macro.sum()) < macro.numel()
    a = quads.trace(o, d, tn, tf, off, occ, N)
    b = quads.trace(o, d, tn, tf, off, occ, N, macro=macro)
    assert int(a[3].sum()) > 100
    assert torch.equal(a[3], b[3]) and torch.equal(a[0], b[0]) and torch.allclose(a[2], b[2])


@pytest.mark.skipif(not native.available(), reason="native kernels unavailable")
def test_cap_hint_gives_the_same_hits():
    torch.manual_seed(2)
    N = 10
    off = (torch.rand(N ** 3, 3) - 0.5) * 0.9
    occ = torch.rand(N ** 3) < 0.6
    o = torch.rand(300, 3) * N * 3 - N
    d = torch.rand(300, 3) * N - o
    d = d / d.norm(dim=1, keepdim=True)
    tn, tf = ray_box(o, d, torch.zeros(3), torch.full((3,), float(N)))
    a = quads.trace(o, d, tn, tf, off, occ, N, cap=200)
    b = quads.trace(o, d, tn, tf, off, occ, N, cap=200, cap_hint=3)
    assert int(a[3].sum(1).max()) > 3  # the hint really was too small for some rays
    assert torch.equal(a[3], b[3]) and torch.equal(a[0], b[0]) and torch.equal(a[2], b[2])


@pytest.mark.parametrize("use_native", PATHS)
def test_trace_quad_mask_drops_exactly_the_masked_quads(use_native):
    N = 8
    o, d, tn, tf = random_rays(N, 64, 11)
    off = random_offsets(N, 11)
    occ = torch.ones(N ** 3, dtype=torch.bool)
    g = torch.Generator().manual_seed(2)
    mask = torch.rand(3 * N ** 3, generator=g) > 0.5
    full = quads.trace(o, d, tn, tf, off, occ, N, use_native=use_native)
    cut = quads.trace(o, d, tn, tf, off, occ, N, use_native=use_native, quad_mask=mask)
    for r in range(o.shape[0]):
        keep = full[0][r][full[3][r]]
        keep = keep[mask[keep // 2]]  # the unmasked hits, in the same depth order
        assert torch.equal(cut[0][r][cut[3][r]], keep)
    assert int(cut[3].sum()) < int(full[3].sum())


def test_bilinear_texels_hand_case():
    """Patch 5 (texel centres at k/4): a hit on T1 with b1 = 0.3, b2 = 0.7 is at (s, t) = (0.3, 1.0),
    lattice (1.2, 4.0): texels k in {1, 2}, l in {3, 4} (the last interval, never past the patch),
    weights (0.8, 0.2) x (0, 1)."""
    qt = torch.tensor([1])  # quad 0, triangle 1
    ks, ls, w = quads.bilinear_texels(qt, torch.tensor([0.3]), torch.tensor([0.7]), 5)
    assert torch.allclose(ks[0] * 4, torch.tensor([1.0, 2.0, 1.0, 2.0]))
    assert torch.allclose(ls[0] * 4, torch.tensor([3.0, 3.0, 4.0, 4.0]))
    assert torch.allclose(w[0], torch.tensor([0.0, 0.0, 0.8, 0.2]), atol=1e-6)


def test_bilinear_texels_hold_the_nearest_texel_and_sum_to_one():
    g = torch.Generator().manual_seed(0)
    M, P = 500, 6
    qt = torch.randint(0, 2, (M,), generator=g)
    b1, b2 = torch.rand(M, generator=g), torch.rand(M, generator=g)
    over = b1 + b2 > 1
    b1, b2 = torch.where(over, 1 - b1, b1), torch.where(over, 1 - b2, b2)
    ks, ls, w = quads.bilinear_texels(qt, b1, b2, P)
    assert torch.allclose(w.sum(1), torch.ones(M)) and bool((w >= 0).all())
    m = P - 1
    s, t = quads.quad_st(qt, b1, b2)
    near_k, near_l = torch.round(s * m), torch.round(t * m)
    k, rows = torch.round(ks * m), torch.round(ls * m)
    assert bool(((k == near_k[:, None]) & (rows == near_l[:, None])).any(1).all())
    assert int(k.min()) >= 0 and int(k.max()) <= m and int(rows.max()) <= m
    # the blend of the texel coordinates is the hit itself (bilinear reproduces a linear function)
    assert torch.allclose((w * ks).sum(1), s, atol=1e-6) and torch.allclose((w * ls).sum(1), t, atol=1e-6)
