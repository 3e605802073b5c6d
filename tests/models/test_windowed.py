"""Early-stopping rendering (models/windowed) agrees with the full render under no_grad."""

import pytest
import torch

from heritage_nerf.models.feature_mesh import FeatureMesh, ModelConfig
from heritage_nerf.models.space import BoxSpace, ContractedSpace


def _model(space, frozen: bool):
    torch.manual_seed(0)
    m = FeatureMesh(ModelConfig(resolution=8, feature_dim=4, hidden=8, init_opacity=0.6, patch=3), space=space)
    with torch.no_grad():
        m.table.normal_(0, 3.0)  # a mix of opaque and clear cells
    if frozen:
        m.freeze_opacity()
    return m


def _rays(R=96):
    g = torch.Generator().manual_seed(1)
    o = torch.tensor([[0.3, -0.2, 3.0]]).repeat(R, 1)
    d = torch.nn.functional.normalize(torch.randn(R, 3, generator=g) * 0.35 + torch.tensor([0.0, 0.0, -1.0]), dim=-1)
    return o, d


@pytest.mark.parametrize("space", [BoxSpace([0.0, 0.0, 0.0], 1.0, 8), ContractedSpace([0.0, 0.0, 0.0], 1.0, 8, 2, 8.0)])
@pytest.mark.parametrize("frozen", [False, True])
@pytest.mark.parametrize("terminate", [False, True])
def test_windowed_matches_full_render(space, frozen, terminate):
    m = _model(space, frozen)
    o, d = _rays()
    bg = torch.tensor([0.2, 0.5, 0.9])
    with torch.no_grad():
        for kw in ({"continuous": True, "binary": False},
                   {"continuous": False, "binary": True},
                   {"continuous": False, "binary": True, "supersample": 2, "quantize": True}):
            ref = m.render(o, d, bg, **kw)
            fast = m.render(o, d, bg, early_stop=True, terminate=terminate, **kw)
            for k in ("rgb", "depth", "acc", "rgb_binary", "depth_binary", "acc_binary"):
                if k not in ref:
                    continue
                if k.endswith("_binary") and terminate and space.curved_cells() is not None:
                    # In a contracted shell the renderer takes hits on the quads' world
                    # triangles, the tracer's stop judges opacity at the grid hit: where two
                    # grid-opaque hits are both world misses (a ray between the triangles the
                    # grid chord found), the early stop ends the ray there (see
                    # functional/early_stop.keep_prefix, curved). This random model is opaque
                    # almost everywhere in its 2-cell shell, the worst case.
                    off = (fast[k] - ref[k]).reshape(ref[k].shape[0], -1).abs().amax(-1) > 1e-4
                    assert float(off.float().mean()) <= 0.1, (k, kw, float(off.float().mean()))
                    continue
                assert torch.allclose(fast[k], ref[k], atol=1e-4), (k, kw, (fast[k] - ref[k]).abs().max())
            assert fast["hits"] <= ref["hits"]


def test_rays_stop_once_settled():
    from heritage_nerf.models.windowed import render_windowed

    m = _model(ContractedSpace([0.0, 0.0, 0.0], 1.0, 8, 2, 8.0), False)
    o, d = _rays()
    with torch.no_grad():
        ref = m.render(o, d, None, continuous=True, binary=False)
        fast = render_windowed(m, o, d, None, continuous=True, binary=False, stop_T=0.05)
        assert fast["hits"] < 0.8 * ref["hits"]
        # what a stopped ray leaves out is at most stop_T of colour (no background here)
        assert (fast["rgb"] - ref["rgb"]).abs().max() <= 0.05 + 1e-5
        assert (ref["acc"] - fast["acc"]).max() <= 0.05 + 1e-5
        binary = m.render(o, d, None, continuous=False, binary=True)
        fast_b = m.render(o, d, None, continuous=False, binary=True, early_stop=True)
        assert fast_b["hits"] < binary["hits"]  # rays end at their first opaque hit
