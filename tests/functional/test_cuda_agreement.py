"""CUDA runs the plain-torch paths of every compiled CPU kernel: the same hits, hit geometry,
trilinear features, early ray termination and renders as the CPU (skipped without a GPU; the
place for CUDA kernels' agreement tests once they exist)."""

from __future__ import annotations

import pytest
import torch

from heritage_nerf.functional import hashgrid, quads
from heritage_nerf.models.feature_mesh import FeatureMesh, ModelConfig
from heritage_nerf.models.space import BoxSpace

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


def _model():
    torch.manual_seed(0)
    m = FeatureMesh(ModelConfig(resolution=8, feature_dim=4, hidden=8, init_opacity=0.6, patch=3),
                    space=BoxSpace([0.0, 0.0, 0.0], 1.0, 8))
    with torch.no_grad():
        m.table.normal_(0, 3.0)
        m.offsets.uniform_(-0.3, 0.3)
    return m


def _rays(R=256):
    g = torch.Generator().manual_seed(1)
    o = torch.tensor([[0.3, -0.2, 3.0]]).repeat(R, 1)
    d = torch.nn.functional.normalize(torch.randn(R, 3, generator=g) * 0.35 + torch.tensor([0.0, 0.0, -1.0]), dim=-1)
    return o, d


def test_trace_geometry_and_features_agree_with_the_cpu():
    m = _model()
    o, d = _rays()
    seg = m.space.segments(o, d)
    args = (seg.og, seg.dg, seg.tn, seg.tf, m.offsets.detach(), m.occupancy, m.res, 64)
    cpu = quads.trace(*args)
    gpu = quads.trace(*(a.cuda() if torch.is_tensor(a) else a for a in args))
    assert torch.equal(cpu[3], gpu[3].cpu()) and torch.equal(cpu[0], gpu[0].cpu())
    lin = cpu[3].reshape(-1).nonzero()[:, 0]
    qt, cell, ray = cpu[0].reshape(-1)[lin], cpu[1].reshape(-1)[lin], lin // cpu[3].shape[1]
    a = quads.hit_geometry(qt, cell, ray, seg.og, seg.dg, m.offsets.detach(), m.res)
    b = quads.hit_geometry(qt.cuda(), cell.cuda(), ray.cuda(), seg.og.cuda(), seg.dg.cuda(),
                           m.offsets.detach().cuda(), m.res)
    for x, y in zip(a, b):
        assert torch.allclose(x, y.cpu(), atol=1e-5)
    ijk = quads.unflatten_index(cell, m.res)
    fa = hashgrid.interpolate(m.table.detach(), ijk, a[3], m.res)
    fb = hashgrid.interpolate(m.table.detach().cuda(), ijk.cuda(), a[3].cuda(), m.res)
    assert torch.allclose(fa, fb.cpu(), atol=1e-5)


@pytest.mark.parametrize("terminate", [False, True])
def test_render_agrees_with_the_cpu(terminate):
    m = _model()
    o, d = _rays()
    bg = torch.tensor([0.2, 0.5, 0.9])
    a = m.render(o, d, bg, terminate=terminate)
    g = m.cuda()
    b = g.render(o.cuda(), d.cuda(), bg.cuda(), terminate=terminate)
    for k in ("rgb", "rgb_binary", "depth", "acc"):
        assert torch.allclose(a[k], b[k].cpu(), atol=1e-4), k
