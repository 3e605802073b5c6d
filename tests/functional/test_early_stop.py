"""functional/early_stop: the settling rule by hand, and the compiled tracer's early ray
termination against the plain-torch rule on a full trace (same hits kept), in box and
contracted spaces, at hit points and at texel points; then the render and its gradients with
and without termination (FeatureMesh.render(terminate=True)) agree within the dropped weight."""

from __future__ import annotations

import pytest
import torch

from heritage_nerf.functional import early_stop, native, quads
from heritage_nerf.models.feature_mesh import FeatureMesh, ModelConfig
from heritage_nerf.models.space import BoxSpace, ContractedSpace

needs_native = pytest.mark.skipif(not native.available(), reason="native kernels unavailable")


def test_keep_prefix_by_hand():
    alpha = torch.tensor([[0.2, 0.9, 0.99, 0.5, 0.0],    # continuous: T after = .8, .08, .0008 -> stop at 3rd
                          [0.1, 0.1, 0.0, 0.0, 0.0],     # never settles: all 3 valid kept
                          [0.6, 0.1, 0.1, 0.0, 0.0],     # binary: first opaque is hit 0
                          [0.3, 0.3, 0.6, 0.0, 0.0]])    # T after = .7, .49, .196; opaque at hit 2
    valid = torch.tensor([[1, 1, 1, 1, 0], [1, 1, 1, 0, 0], [1, 1, 1, 0, 0], [1, 1, 1, 0, 0]], dtype=torch.bool)
    keep = early_stop.keep_prefix(alpha, valid, stop_T=1e-2, opaque=1.0)
    assert keep.sum(1).tolist() == [3, 3, 3, 3]
    keep = early_stop.keep_prefix(alpha, valid, stop_T=0.0, opaque=0.5)
    assert keep.sum(1).tolist() == [2, 3, 1, 3]
    # both needed: the later of the two (last row: transmittance settles at hit 1, binary at 2)
    keep = early_stop.keep_prefix(alpha, valid, stop_T=0.5, opaque=0.5)
    assert keep.sum(1).tolist() == [2, 3, 1, 3]


def test_trim_rows_carries_transmittance_across_segments():
    # ray 0 = segments 0, 1; ray 1 = segment 2. alpha 0.9 each: T after 2 hits = 0.01
    alpha = torch.full((3, 2), 0.9)
    valid = torch.ones(3, 2, dtype=torch.bool)
    n = early_stop.trim_rows(alpha, valid, torch.tensor([0, 0, 1]), stop_T=0.05, opaque=1.0).sum(1)
    assert n.tolist() == [2, 0, 2]


def test_clear_hits_are_dropped_and_count_for_nothing():
    alpha = torch.tensor([[0.0005, 0.9, 0.0002, 0.95, 0.5]])
    valid = torch.ones(1, 5, dtype=torch.bool)
    keep = early_stop.keep_prefix(alpha, valid, stop_T=1e-2, opaque=1.0, min_alpha=1e-3)
    assert keep.tolist() == [[False, True, False, True, False]]  # T after the 0.95 hit: 0.005


def _model(space, seed=0, frozen=False, patch=3):
    torch.manual_seed(seed)
    m = FeatureMesh(ModelConfig(resolution=8, feature_dim=4, hidden=8, init_opacity=0.6, patch=patch), space=space)
    with torch.no_grad():
        m.table.normal_(0, 3.0)  # a mix of opaque and clear cells
        m.offsets.uniform_(-0.3, 0.3)
        for p in [*m.texture_mlp.parameters(), *m.colour_mlp.parameters()]:
            p.mul_(3.0)
    if frozen:
        m.freeze_opacity()
    return m


def _rays(R=256, seed=1):
    g = torch.Generator().manual_seed(seed)
    o = torch.tensor([[0.3, -0.2, 3.0]]).repeat(R, 1)
    d = torch.nn.functional.normalize(torch.randn(R, 3, generator=g) * 0.35 + torch.tensor([0.0, 0.0, -1.0]), dim=-1)
    return o, d


SPACES = [pytest.param(BoxSpace([0.0, 0.0, 0.0], 1.0, 8), id="box"),
          pytest.param(ContractedSpace([0.0, 0.0, 0.0], 1.0, 8, 2, 8.0), id="contract")]
RULES = [pytest.param(dict(continuous=True, binary=False), id="continuous"),
         pytest.param(dict(continuous=False, binary=True), id="binary"),
         pytest.param(dict(continuous=True, binary=True), id="both"),
         pytest.param(dict(continuous=False, binary=True, quantize=True), id="binary-texel")]


@needs_native
@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("flags", RULES)
@pytest.mark.parametrize("min_alpha", [0.0, 0.05])
def test_native_termination_keeps_the_reference_prefix(space, flags, min_alpha):
    m = _model(space)
    o, d = _rays()
    rule = m.stop_rule(flags["continuous"], flags["binary"], flags.get("quantize", False), 1e-2, min_alpha)
    seg = m.space.segments(o, d)
    seg_ray = seg.ray if seg.ray.shape[0] != o.shape[0] else None
    args = (seg.og, seg.dg, seg.tn, seg.tf, m.offsets, m.occupancy, m.res, 64)
    q_ref, c_ref, t_ref, v_ref, _ = quads.trace(*args, use_native=False, stop=rule, seg_ray=seg_ray)
    q_nat, c_nat, t_nat, v_nat, _ = quads.trace(*args, use_native=True, stop=rule, seg_ray=seg_ray)
    _, _, _, v_full, _ = quads.trace(*args, use_native=True)
    n_ref, n_nat, n_full = v_ref.sum(1), v_nat.sum(1), v_full.sum(1)
    assert int(n_full.sum()) > int(n_ref.sum()) > 0, "the test must drop some hits and keep some"
    # the same hits kept (the plain trace itself agrees with the compiled one, tests/test_quads.py)
    assert torch.equal(n_nat, n_ref)
    k = min(q_ref.shape[1], q_nat.shape[1])
    assert torch.equal(q_nat[:, :k], q_ref[:, :k]) and torch.equal(c_nat[:, :k], c_ref[:, :k])


@needs_native
def test_termination_with_a_small_cap_hint_retraces_whole_rays():
    m = _model(ContractedSpace([0.0, 0.0, 0.0], 1.0, 8, 2, 8.0))
    o, d = _rays()
    rule = m.stop_rule(True, False, False, 1e-3)
    seg = m.space.segments(o, d)
    args = (seg.og, seg.dg, seg.tn, seg.tf, m.offsets, m.occupancy, m.res, 64)
    _, _, _, v_a, _ = quads.trace(*args, stop=rule, seg_ray=seg.ray)
    _, _, _, v_b, _ = quads.trace(*args, stop=rule, seg_ray=seg.ray, cap_hint=1)
    assert torch.equal(v_a.sum(1), v_b.sum(1))


@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("flags", [pytest.param(dict(continuous=True, binary=False), id="continuous"),
                                   pytest.param(dict(continuous=True, binary=True), id="both"),
                                   pytest.param(dict(continuous=False, binary=True, supersample=2,
                                                     quantize=True), id="binary-ss-texel")])
def test_render_and_gradients_agree_with_and_without_termination(space, flags):
    m = _model(space, frozen=flags.get("quantize", False))
    o, d = _rays(R=256 if "supersample" not in flags else 64 * 4)
    bg = torch.tensor([0.2, 0.5, 0.9])
    outs, grads = [], []
    # colour_eps (the continuous cut-off; rays stop at half of it) small: a hidden hit's opacity
    # gradient is ~its transmittance T_j, and a ray may drop dozens of them (contracted shell),
    # so the opacity gradients move by up to ~Σ T_j per ray (training: colour_eps = 1e-4, whose
    # effect on quality is measured in benchmarks/speed_bench.py)
    eps = 1e-6
    for terminate in (False, True):
        m.zero_grad()
        out = m.render(o, d, bg, terminate=terminate, colour_eps=eps, **flags)
        loss = sum(out[k].square().sum() for k in ("rgb", "rgb_binary") if k in out)
        loss.backward()
        outs.append(out)
        grads.append({n: p.grad.clone() for n, p in m.named_parameters() if p.grad is not None})
    full, cut = outs
    assert cut["hits"] < full["hits"]
    # The binary-only render takes hits in a contracted shell on the quads' world triangles
    # while the tracer's stop judges opacity at the grid hit (FeatureMesh._world_hits): a ray
    # whose two grid-opaque hits are both world misses (it passes between the triangles the
    # grid chord found) stops there. This random model is opaque almost everywhere in its
    # 2-cell shell, the worst case; the rest must agree as everywhere else.
    world = flags.get("binary") and not flags.get("continuous") and space.curved_cells() is not None
    for k in ("rgb", "depth", "acc", "rgb_binary", "depth_binary", "acc_binary"):
        if k in full:  # the dropped hits weigh < colour_eps / 2 per ray (depth: times their t)
            tol = 1e-5 * (float(full[k].detach().abs().max()) if k.startswith("depth") else 1.0)
            if world:
                off = (cut[k] - full[k]).reshape(full[k].shape[0], -1).abs().amax(-1) > tol
                assert float(off.float().mean()) <= 0.1, (k, float(off.float().mean()))
                continue
            assert torch.allclose(cut[k], full[k], atol=tol), (k, (cut[k] - full[k]).abs().max())
    if world:
        return  # the pixels that differ carry different gradients
    assert grads[0].keys() == grads[1].keys()
    for n in grads[0]:
        g0, g1 = grads[0][n], grads[1][n]
        rel = 1e-3
        assert torch.allclose(g1, g0, atol=rel * float(g0.abs().max()) + 1e-7), (n, (g1 - g0).abs().max())
