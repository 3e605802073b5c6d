"""models/feature_mesh and models/mlps on a tiny grid (resolution 8): render outputs, the
binary first-hit rule, empty grids, gradients (plain and row-sparse), occupancy, MLP export."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from heritage_nerf.functional import hashgrid, quads
from heritage_nerf.functional.rays import ray_box
from heritage_nerf.models.feature_mesh import FeatureMesh, ModelConfig
from heritage_nerf.models.mlps import ColourMLP

N = 8
BG = torch.tensor([0.2, 0.4, 0.6])


def make_model(seed=0, textured=True, opaque=False, levels=0) -> FeatureMesh:
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        cfg = ModelConfig(resolution=N, feature_dim=4, hidden=8, texture_levels=levels, texture_base=4,
                          patch=5, texture_log2_table=10)
        m = FeatureMesh(cfg, centre=[0.1, -0.2, 0.0], half=1.0)
        if textured:  # features and geometry that vary in space
            m.table.data = torch.randn_like(m.table) * 2.0
            if m.fine is not None:
                m.fine.data = torch.randn_like(m.fine)
            m.offsets.data = (torch.rand_like(m.offsets) * 2 - 1) * 0.3
            for p in [*m.texture_mlp.parameters(), *m.colour_mlp.parameters()]:
                p.data *= 3.0
        if opaque:  # every hit: alpha = sigmoid(10) > 0.5
            last = m.opacity_mlp.layers[-1]
            last.weight.data.zero_()
            last.bias.data.fill_(10.0)
    return m


def make_rays(R, seed=0, spread=0.5):
    g = torch.Generator().manual_seed(seed)
    origin = torch.tensor([0.3, 0.2, 3.0])
    target = torch.tensor([0.1, -0.2, 0.0]) + (torch.rand(R, 3, generator=g) * 2 - 1) * spread
    d = target - origin
    return origin.expand(R, 3).clone(), d / d.norm(dim=-1, keepdim=True)


def first_hits(m: FeatureMesh, o, d):
    """Each ray's nearest hit, recomputed step by step here: ``(qt, t, b1, b2)`` ``[R]`` (grid
    distance) and the grid rays ``(og, dg)``."""
    og, dg = m.to_grid(o, d)
    tn, tf = ray_box(og, dg, torch.zeros(3), torch.full((3,), float(N)))
    qt, _, _, valid, _ = quads.trace(og, dg, tn, tf, m.offsets, m.occupancy, N)
    assert bool(valid[:, 0].all()), "every test ray must hit"
    p = m.vertices().detach()[quads.triangle_corner_cells(qt[:, 0], N)]
    t, b1, b2 = quads.ray_triangle(og, dg, p[:, 0], p[:, 1], p[:, 2])
    return qt[:, 0], t, b1, b2, og, dg


def first_hit_texture(m: FeatureMesh, o, d):
    """Texture features ``[R, 8]`` at each ray's nearest hit, recomputed step by step here."""
    _, t, _, _, og, dg = first_hits(m, o, d)
    x = og + t[:, None] * dg
    cell = x.floor().long()
    h = hashgrid.interpolate_reference(m.table.detach(), cell, x - cell, N)
    return torch.sigmoid(m.texture_mlp(h))


@pytest.mark.parametrize("kw,P", [({}, 12), ({"supersample": 2}, 3), ({"quantize": True}, 12),
                                  ({"continuous": False}, 12), ({"binary": False}, 12)])
def test_render_shapes_and_finite(kw, P):
    m = make_model()
    o, d = make_rays(12)
    out = m.render(o, d, BG, **kw)
    M = out["hits"]
    assert M > 12 and out["alpha"].shape == (M,) and out["hit_qt"].shape == (M,)
    assert out["overflow"] == 0
    if kw.get("continuous", True):
        assert out["rgb"].shape == (12, 3) and out["depth"].shape == (12,) and out["acc"].shape == (12,)
        assert out["hit_cell"].shape == (M,) and out["hit_weight"].shape == (M,)
    else:
        assert "rgb" not in out
    if kw.get("binary", True):
        assert out["rgb_binary"].shape == (P, 3)
        assert out["acc_binary"].shape == (P,) and out["depth_binary"].shape == (P,)
    else:
        assert "rgb_binary" not in out
    for k, v in out.items():
        if isinstance(v, torch.Tensor) and v.is_floating_point():
            assert bool(torch.isfinite(v).all()), k
    if "rgb" in out:
        assert bool(((out["rgb"] >= 0) & (out["rgb"] <= 1)).all())
        assert bool(((out["acc"] > 0) & (out["acc"] < 1)).all())  # init opacity: partly transparent


@pytest.mark.parametrize("grad", [True, False])
def test_binary_all_opaque_is_first_hit_colour(grad):
    m = make_model(opaque=True)
    o, d = make_rays(10, seed=1)
    with torch.set_grad_enabled(grad):
        out = m.render(o, d, BG)
    with torch.no_grad():
        want = m.colour_mlp.rgb(first_hit_texture(m, o, d), d)
    assert float(want.std(0).max()) > 1e-3  # rays see different colours
    assert torch.allclose(out["rgb_binary"], want, atol=1e-5)
    assert torch.allclose(out["acc_binary"], torch.ones(10))
    assert torch.allclose(out["rgb"], want, atol=1e-3)  # alpha = sigmoid(10): nearly binary


def test_supersampled_binary_averages_features_then_shades():
    m = make_model(opaque=True)
    o, d = make_rays(12, seed=2, spread=0.05)
    # pixel 2: its last two sub-rays point away from the grid and see the background
    d[10:] = torch.tensor([0.0, 0.0, 1.0])
    with torch.no_grad():
        out = m.render(o, d, BG, supersample=2)
        f = first_hit_texture(m, o[:10], d[:10])
        want = []
        for p, n_hit in ((0, 4), (1, 4), (2, 2)):
            sl = slice(4 * p, 4 * p + n_hit)
            dm = d[sl].mean(0, keepdim=True)
            rgb = m.colour_mlp.rgb(f[sl].mean(0, keepdim=True), dm / dm.norm())
            cov = n_hit / 4
            want.append(cov * rgb[0] + (1 - cov) * BG)
    assert torch.allclose(out["rgb_binary"], torch.stack(want), atol=1e-5)
    assert torch.allclose(out["acc_binary"], torch.tensor([1.0, 1.0, 0.5]))


@pytest.mark.parametrize("kw", [{}, {"supersample": 2}, {"quantize": True}])
def test_empty_occupancy_renders_background(kw):
    m = make_model()
    m.occupancy[:] = False
    o, d = make_rays(8)
    out = m.render(o, d, BG, **kw)
    assert out["hits"] == 0
    assert torch.equal(out["rgb"], BG.expand(8, 3))
    assert torch.equal(out["acc"], torch.zeros(8)) and torch.equal(out["depth"], torch.zeros(8))
    P = 8 // (kw.get("supersample", 1) ** 2)
    assert torch.equal(out["rgb_binary"], BG.expand(P, 3))
    assert torch.equal(out["acc_binary"], torch.zeros(P))


def _loss(out):
    target = torch.tensor([0.9, 0.1, 0.5])
    return ((out["rgb"] - target) ** 2).mean() + ((out["rgb_binary"] - target) ** 2).mean() + out["depth"].mean()


@pytest.mark.parametrize("levels", [0, 3])
def test_gradients_reach_every_parameter(levels):
    m = make_model(levels=levels)
    o, d = make_rays(12)
    _loss(m.render(o, d, BG)).backward()
    for name, p in m.named_parameters():
        if name.startswith("snap_"):  # the frozen snapshot of the continuous model
            assert not p.requires_grad and p.grad is None, name
            continue
        assert p.grad is not None, name
        assert bool(torch.isfinite(p.grad).all()), name
        if name.endswith("weight") or name in ("table", "offsets", "fine"):
            assert float(p.grad.abs().sum()) > 0, name


@pytest.mark.parametrize("levels", [0, 3])
def test_row_sparse_sinks_match_plain_gradients(levels):
    a = make_model(seed=3, levels=levels)
    b = copy.deepcopy(a)
    sinks = a.use_row_sparse_grads()
    o, d = make_rays(12, seed=3)
    out_a = a.render(o, d, BG)
    out_b = b.render(o, d, BG)
    assert torch.equal(out_a["rgb"], out_b["rgb"])
    _loss(out_a).backward()
    _loss(out_b).backward()
    assert a.table.grad is None and a.offsets.grad is None  # they went to the sinks
    for name in ("table", "offsets", "fine")[:3 if levels else 2]:
        want = getattr(b, name).grad
        assert float(want.abs().sum()) > 0
        assert torch.allclose(sinks[name].grad, want, atol=1e-7, rtol=1e-5), name
        assert bool((sinks[name].touched.bool() | (want == 0).all(1)).all())  # rows with gradient are touched
    used = quads.triangle_corner_cells(out_a["hit_qt"], a.res).reshape(-1)
    assert set(sinks["offsets"].rows().tolist()) == set(used.tolist())
    for (name, pa), (_, pb) in zip(a.named_parameters(), b.named_parameters()):
        if pb.grad is not None and name not in ("table", "offsets", "fine"):
            assert torch.allclose(pa.grad, pb.grad, atol=1e-7, rtol=1e-5), name


def test_update_occupancy_threshold_and_carve():
    m = make_model(textured=False)  # opacity ~ init_opacity = 0.1 everywhere
    g = torch.Generator().manual_seed(0)
    assert m.update_occupancy(threshold=0.99, generator=g) == 0.0
    assert not bool(m.occupancy.any())
    assert m.update_occupancy(threshold=0.05, generator=g) == 1.0
    assert bool(m.occupancy.all())
    o, d = make_rays(4)
    m.occupancy[:] = False
    m.update_occupancy(threshold=0.99, generator=g)
    assert m.render(o, d, BG)["hits"] == 0

    m = make_model(textured=False)
    mask = torch.rand(N ** 3, generator=g) < 0.3
    m.set_carve(mask)
    assert torch.equal(m.occupancy, mask)
    frac = m.update_occupancy(threshold=0.05, generator=g)
    assert torch.equal(m.occupancy, mask) and abs(frac - float(mask.float().mean())) < 1e-6
    assert bool((m.occ_value[mask] > 0.05).all())
    assert m.set_binary_occupancy(0.05) == frac and torch.equal(m.occupancy_binary, mask)


def test_corner_alpha_max_is_the_max_over_each_cells_corners():
    m = make_model(textured=False)
    base = float(torch.sigmoid(m.opacity_mlp(m.table[:1]))[0, 0])
    with torch.no_grad():  # raise the opacity of corner (2, 3, 4) only
        slot = hashgrid.corner_slots(torch.tensor([2, 3, 4]), N + 1, m.table.shape[0])
        for scale in (3.0, -3.0, 10.0, -10.0):
            m.table[slot] = scale * torch.ones(m.table.shape[1])
            high = float(torch.sigmoid(m.opacity_mlp(m.table[slot][None]))[0, 0])
            if high > base + 0.05:
                break
    assert high > base + 0.05
    v = m.corner_alpha_max().reshape(N, N, N)
    touching = torch.zeros(N, N, N, dtype=torch.bool)
    touching[1:3, 2:4, 3:5] = True  # the 8 cells that have (2, 3, 4) as a corner
    assert torch.allclose(v[touching], torch.full((8,), high), atol=1e-6)
    assert torch.allclose(v[~touching], torch.full((N ** 3 - 8,), base), atol=1e-4)  # table init noise


def test_colour_mlp_export_layout_and_numpy_forward():
    with torch.random.fork_rng():
        torch.manual_seed(0)
        mlp = ColourMLP()
    ex = mlp.export()
    assert sorted(ex) == sorted(f"{i}_{k}" for i in range(3) for k in ("weights", "bias"))
    shapes = {k: np.asarray(v).shape for k, v in ex.items()}
    assert shapes == {"0_weights": (11, 16), "0_bias": (16,), "1_weights": (16, 16), "1_bias": (16,),
                      "2_weights": (16, 3), "2_bias": (3,)}
    assert sum(np.asarray(v).size for v in ex.values()) == 515  # the published 11-16-16-3 network
    g = torch.Generator().manual_seed(1)
    f = torch.rand(20, 8, generator=g)
    d = torch.nn.functional.normalize(torch.randn(20, 3, generator=g), dim=-1)
    x = np.concatenate([f.numpy(), d.numpy()], 1).astype(np.float64)
    for i in range(3):
        x = x @ np.asarray(ex[f"{i}_weights"]) + np.asarray(ex[f"{i}_bias"])
        if i < 2:
            x = np.maximum(x, 0)
    rgb = 1 / (1 + np.exp(-x))
    with torch.no_grad():
        want = mlp.rgb(f, d).numpy()
    assert np.allclose(rgb, want, atol=1e-6)


def test_frozen_continuous_model_is_the_snapshot():
    """After freeze_opacity, fine-tuning texture features must not change the continuous model."""
    m = make_model()
    o, d = make_rays(12)
    before = m.render(o, d, BG, binary=False)["rgb"]
    m.freeze_opacity()
    with torch.no_grad():
        m.table.add_(0.3 * torch.randn_like(m.table))
        for p in m.colour_mlp.parameters():
            p.add_(0.3)
    after = m.render(o, d, BG, binary=False)["rgb"]
    assert torch.allclose(before, after, atol=1e-6)
    moved = m.render(o, d, BG, continuous=False)["rgb_binary"]
    assert moved.shape == (12, 3)


def test_texture_encoding_layout_and_detail():
    """The encoding's finest level defaults to one cell per texel; the texture reads it, the
    opacity does not (so the tracer's stopping rule is unchanged)."""
    m = make_model(levels=3)
    lv = m.texture_levels
    assert lv.res == (4, 11, 32) and m.texture_mlp.layers[0].in_features == 4 + 3 * 2  # 32 = 8 x (5 - 1)
    cell = torch.tensor([[3, 4, 5], [3, 4, 5]])
    frac = torch.tensor([[0.5, 0.5, 0.5], [0.52, 0.5, 0.5]])
    h = m.features(cell, frac)
    a = m.alpha_at(cell, frac, h)
    pos = cell.float() + frac
    f = m.texture_at(h, pos=pos)
    m.fine.data.zero_()
    assert torch.equal(m.alpha_at(cell, frac, h), a)  # opacity ignores the encoding
    assert not torch.allclose(m.texture_at(h, pos=pos), f)  # the texture reads it
    with pytest.raises(ValueError, match="pos"):
        m.texture_at(h)


def test_frozen_snapshot_keeps_its_texture_encoding():
    m = make_model(levels=3)
    o, d = make_rays(16)
    m.freeze_opacity()
    before = m.render(o, d, BG, continuous=True, binary=False)["rgb"]
    m.fine.data.add_(1.0)  # the last stage fine-tunes the binary model's encoding
    m.texture_mlp.layers[0].bias.data.add_(1.0)
    assert torch.equal(m.render(o, d, BG, continuous=True, binary=False)["rgb"], before)


def _texel_feature(m: FeatureMesh, qt, s, t):
    """8-bit features ``[R, 8]`` of the texel at quad coordinates ``(s, t)`` (as baking stores them)."""
    cell, frac = quads.patch_point(qt, s, t, m.offsets, N)
    f = torch.sigmoid(m.texture_mlp(m.features(cell, frac)))
    q = torch.round(f * 255)
    return torch.cat([q[:, :1].clamp(min=1), q[:, 1:]], 1) / 255


def test_quantised_bilinear_model_blends_the_four_texels_around_each_hit():
    m = make_model(opaque=True)
    assert m.texel_filter == "bilinear"  # the default
    o, d = make_rays(24, seed=3)
    with torch.no_grad():
        got = m.render(o, d, BG, continuous=False, quantize=True)["rgb_binary"]
        qt, _, b1, b2, _, _ = first_hits(m, o, d)
        ks, ls, w = quads.bilinear_texels(qt, b1, b2, m.patch)
        f = sum(w[:, i:i + 1] * _texel_feature(m, qt, ks[:, i], ls[:, i]) for i in range(4))
        want = m.colour_mlp.rgb(f, d)
        m.texel_filter = "nearest"
        near = m.render(o, d, BG, continuous=False, quantize=True)["rgb_binary"]
        s, t = quads.quad_st(qt % 2, b1, b2)
        mm = m.patch - 1
        want_near = m.colour_mlp.rgb(_texel_feature(m, qt, torch.round(s * mm) / mm, torch.round(t * mm) / mm), d)
    assert torch.allclose(got, want, atol=1e-5)
    assert torch.allclose(near, want_near, atol=1e-5)
    assert float((got - near).abs().max()) > 1e-3  # the two filters do read differently


def test_bilinear_blend_skips_empty_texels_and_renormalises(monkeypatch):
    m = make_model(opaque=True)
    o, d = make_rays(16, seed=4)
    with torch.no_grad():
        qt, _, b1, b2, _, _ = first_hits(m, o, d)
        ks, ls, w = quads.bilinear_texels(qt, b1, b2, m.patch)
        feats = [_texel_feature(m, qt, ks[:, i], ls[:, i]) for i in range(4)]
        full = m.texel_texture(qt, b1, b2)
        # texel 1 of every hit's four empty (opacity 0), the other three opaque
        real = m.alpha_at
        monkeypatch.setattr(m, "alpha_at", lambda c, f, h=None: real(c, f, h) * (torch.arange(c.shape[0]) % 4 != 1))
        part = m.texel_texture(qt, b1, b2)
    keep = w.clone()
    keep[:, 1] = 0
    only = keep.sum(1) <= 0
    keep[only] = torch.nn.functional.one_hot(w[only].argmax(1), 4).float()
    keep = keep / keep.sum(1, keepdim=True)
    want = sum(keep[:, i:i + 1] * feats[i] for i in range(4))
    assert torch.allclose(full, sum(w[:, i:i + 1] * feats[i] for i in range(4)), atol=1e-6)
    assert torch.allclose(part, want, atol=1e-6)
    assert bool((w[:, 1] > 0.05).any()) and not torch.allclose(part, full, atol=1e-4)


def test_texel_filter_is_saved_with_the_model_and_old_models_read_one_texel():
    m = make_model()
    sd = m.state_dict()
    assert sd["_extra_state"] == {"patch": 5, "texel_filter": "bilinear"}
    m2 = make_model(seed=1)
    m2.texel_filter = "nearest"
    m2.load_state_dict(sd)
    assert m2.texel_filter == "bilinear"
    sd["_extra_state"] = {"patch": 5}  # saved before the filter existed: trained reading one texel
    m2.load_state_dict(sd)
    assert m2.texel_filter == "nearest"
    with pytest.raises(ValueError, match="bilinear, nearest"):
        FeatureMesh(ModelConfig(resolution=N, texel_filter="linear"), centre=[0, 0, 0], half=1.0)
