"""Scene spaces: hand-computed warps, inverses, segments, and a model rendering through each."""

import math

import pytest
import torch

from heritage_nerf.models.feature_mesh import FeatureMesh, ModelConfig
from heritage_nerf.models.space import (
    BoxSpace,
    ContractedSpace,
    NDCSpace,
    reference_pose,
    space_for_scene,
    space_from_dict,
)


def test_box_space_is_the_affine_cube():
    sp = BoxSpace([1.0, 0.0, 0.0], 2.0, 8)
    assert torch.allclose(sp.to_grid(torch.tensor([[-1.0, -2.0, -2.0], [3.0, 2.0, 2.0]])),
                          torch.tensor([[0.0, 0.0, 0.0], [8.0, 8.0, 8.0]]))
    seg = sp.segments(torch.tensor([[-5.0, 0.0, 0.0]]), torch.tensor([[1.0, 0.0, 0.0]]))
    # enters the cube at x = -1 (t = 4), leaves at x = 3 (t = 8): t is the world distance
    assert seg.tn.item() == pytest.approx(4.0) and seg.tf.item() == pytest.approx(8.0)


def test_contraction_hand_values():
    sp = ContractedSpace([0.0, 0.0, 0.0], 1.0, inner=8, shell=2, far=16.0)
    assert sp.res == 12
    # inside the box the warp is affine: y = 0 -> the grid centre, y = 1 -> the box face
    assert torch.allclose(sp.to_grid(torch.tensor([[0.0, 0.0, 0.0], [1.0, 0.5, -1.0]])),
                          torch.tensor([[6.0, 6.0, 6.0], [10.0, 8.0, 2.0]]))
    # r = 2: z = 1 + (1 - 1/2) / (1 - 1/16) = 1 + 8/15; u = M + N + (z - 1) M
    z = 1 + 0.5 / (15 / 16)
    u = sp.to_grid(torch.tensor([[2.0, 0.0, 0.0]]))
    assert u[0, 0].item() == pytest.approx(10 + (z - 1) * 2, abs=1e-5)
    assert u[0, 1].item() == pytest.approx(6.0)
    # the far radius is the grid's edge
    assert sp.to_grid(torch.tensor([[16.0, 0.0, 0.0]]))[0, 0].item() == pytest.approx(12.0)


def test_contraction_round_trip():
    sp = ContractedSpace([0.5, -1.0, 2.0], 1.5, inner=16, shell=4, far=8.0)
    x = torch.randn(500, 3) * 4 + sp.centre
    x = x[((x - sp.centre) / sp.half).abs().amax(-1) < 7.9]
    assert torch.allclose(sp.to_world(sp.to_grid(x)), x, atol=1e-3)
    u = torch.rand(500, 3) * sp.res
    assert torch.allclose(sp.to_grid(sp.to_world(u)), u, atol=1e-3)


def test_contracted_segments_are_contiguous_and_start_at_the_box():
    sp = ContractedSpace([0.0, 0.0, 0.0], 1.0, inner=16, shell=4, far=16.0)
    o = torch.tensor([[5.0, 0.2, 0.1], [5.0, 3.0, 0.0]])
    d = torch.nn.functional.normalize(torch.tensor([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), dim=-1)
    seg = sp.segments(o, d)
    P = seg.og.shape[0] // 2
    assert seg.ray.tolist() == [0] * P + [1] * P
    for r in range(2):
        ends = []
        for p in range(r * P, (r + 1) * P):
            if seg.tf[p] > seg.tn[p]:
                ends.append((seg.og[p] + seg.tn[p] * seg.dg[p], seg.og[p] + seg.tf[p] * seg.dg[p]))
        for (_, b), (a, _) in zip(ends, ends[1:]):
            assert torch.allclose(a, b, atol=1e-4)  # one piece ends where the next begins
    # ray 0 starts where it enters the box, the face x = 1 (u_x = shell + inner)
    first = seg.og[0] + seg.tn[0] * seg.dg[0]
    assert first[0].item() == pytest.approx(sp.shell + sp.inner, abs=1e-4)
    # the box segment's parameter is the world distance: x = 1 at t = 4, x = -1 at t = 6
    assert seg.tn[0].item() == pytest.approx(4.0) and seg.tf[0].item() == pytest.approx(6.0)
    # distance of a hit on a chord: the world point's distance along the ray
    i = torch.tensor([1])
    t = torch.tensor([0.5])
    x = sp.to_world(seg.og[1] + 0.5 * seg.dg[1])
    dist = sp.hit_distance(seg, i, t, o, d)
    assert dist.item() == pytest.approx(float(((x - o[0]) * d[0]).sum()), abs=1e-4)
    assert dist.item() > 6.0  # behind the box


def test_whole_rays_trace_the_shell_before_the_box_too():
    sp = ContractedSpace([0.0, 0.0, 0.0], 1.0, inner=16, shell=4, far=16.0)
    whole = sp.whole_rays()
    assert whole.chords_before == 4 and whole.chords == sp.chords and whole.res == sp.res
    assert whole.whole_rays() is whole  # already whole
    box = BoxSpace([0.0, 0.0, 0.0], 1.0, 16)
    assert box.whole_rays() is box
    o = torch.tensor([[5.0, 0.2, 0.1]])
    d = torch.tensor([[-1.0, 0.0, 0.0]])
    seg = whole.segments(o, d)
    live = (seg.tf > seg.tn).nonzero()[:, 0]
    first = seg.og[live[0]] + seg.tn[live[0]] * seg.dg[live[0]]
    # the camera (x = 5, inside the far box) is where the whole ray starts; the model's own
    # segments start at the box face (u_x = shell + inner, the test above)
    assert sp.to_world(first[None])[0, 0].item() == pytest.approx(5.0, abs=1e-3)
    own = sp.segments(o, d)
    assert (seg.tf > seg.tn).sum() > (own.tf > own.tn).sum()


def test_ndc_hand_values_and_straight_lines():
    sp = NDCSpace(torch.eye(4), (400.0, 400.0), (500.0, 400.0), near=1.0, far=51.0, res=10, extent=1.0)
    # on the optical axis at depth near -> z = -1 (u_z = 0); depth far -> the grid's far edge
    u = sp.to_grid(torch.tensor([[0.0, 0.0, -1.0], [0.0, 0.0, -51.0]]))
    assert u[0].tolist() == pytest.approx([5.0, 5.0, 0.0], abs=1e-5)
    assert u[1, 2].item() == pytest.approx(10.0, abs=1e-4)
    # x_ndc = fx / (W/2) * x / depth = 1.6 * 0.5 / 2 = 0.4 -> u_x = (0.4 + 1) / 2 * 10
    assert sp.to_grid(torch.tensor([[0.5, 0.0, -2.0]]))[0, 0].item() == pytest.approx(7.0, abs=1e-5)
    x = torch.tensor([[0.3, 0.2, -5.0], [1.0, -1.0, -20.0]])
    assert torch.allclose(sp.to_world(sp.to_grid(x)), x, atol=1e-4)
    # a projective map keeps lines straight: three points of a world ray stay collinear
    o, d = torch.tensor([0.2, 0.1, 0.0]), torch.nn.functional.normalize(torch.tensor([0.1, 0.05, -1.0]), dim=0)
    g = sp.to_grid(torch.stack([o + t * d for t in (2.0, 7.0, 30.0)]))
    assert torch.linalg.cross(g[1] - g[0], g[2] - g[0]).norm().item() < 1e-3


def test_space_dict_round_trip():
    for sp in (BoxSpace([0, 1, 2], 3.0, 16), ContractedSpace([0, 0, 0], 1.0, 16, 4, 8.0),
               NDCSpace(torch.eye(4), (300.0, 300.0), (400.0, 300.0), 1.0, 40.0, 16)):
        again = space_from_dict(sp.to_dict())
        u = torch.rand(20, 3) * sp.res
        assert type(again) is type(sp) and again.res == sp.res
        assert torch.allclose(again.to_world(u), sp.to_world(u))
        coarse = sp.with_resolution(8)
        assert coarse.res * sp.res // coarse.res == sp.res  # a uniform scaling of the grid
        assert torch.allclose(coarse.to_world(u * coarse.res / sp.res), sp.to_world(u), atol=1e-4)


def test_reference_pose_is_the_mean_camera():
    a = torch.eye(4)
    b = torch.eye(4)
    b[:3, 3] = torch.tensor([2.0, 0.0, 0.0])
    ref = reference_pose(torch.stack([a, b]))
    assert torch.allclose(ref[:3, :3], torch.eye(3), atol=1e-6)
    assert ref[:3, 3].tolist() == pytest.approx([1.0, 0.0, 0.0])


class _Scene:
    def __init__(self, kind, background=None):
        self.kind, self.background = kind, background
        self.scene_box = torch.tensor([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
        self.c2w = torch.eye(4)[None].repeat(2, 1, 1)
        self.c2w[1, 0, 3] = 0.2
        self.c2w[:, 2, 3] = 3.0
        self.intrinsics = torch.tensor([[100.0, 100.0, 50.0, 40.0]] * 2)
        self.meta = {}

    def cube(self):
        return torch.zeros(3), 1.0


def test_space_for_scene_follows_the_kind():
    cfg = ModelConfig(resolution=16)
    assert isinstance(space_for_scene(_Scene("object", torch.ones(3)), cfg), BoxSpace)
    sp = space_for_scene(_Scene("object"), cfg)  # photographed in its surroundings
    assert isinstance(sp, ContractedSpace) and sp.inner == 16 and sp.shell == 4
    assert isinstance(space_for_scene(_Scene("unbounded"), cfg), ContractedSpace)
    assert space_for_scene(_Scene("room"), cfg).far == 4.0
    ndc = space_for_scene(_Scene("forward"), cfg)
    assert isinstance(ndc, NDCSpace) and ndc.near > 0 and ndc.far > ndc.near


@pytest.mark.parametrize("space", [
    ContractedSpace([0.0, 0.0, 0.0], 1.0, 8, 2, 8.0),
    ContractedSpace([0.0, 0.0, 0.0], 2.0, 8, 2, 8.0, object_half=1.0, margin=2, chords_before=4),
    NDCSpace(torch.eye(4), (40.0, 40.0), (32.0, 32.0), 0.5, 20.0, 8),
])
def test_model_renders_through_every_space(space):
    torch.manual_seed(0)
    m = FeatureMesh(ModelConfig(resolution=8, feature_dim=4, hidden=8, init_opacity=0.3), space=space)
    R = 64
    o = torch.tensor([[0.0, 0.0, 3.0]]).repeat(R, 1)
    d = torch.nn.functional.normalize(torch.randn(R, 3) * 0.3 + torch.tensor([0.0, 0.0, -1.0]), dim=-1)
    out = m.render(o, d, torch.zeros(3), continuous=True, binary=False)
    assert out["hits"] > R  # several hits per ray, across the box and the shell / NDC depth range
    assert torch.isfinite(out["rgb"]).all() and torch.isfinite(out["depth"]).all()
    depth = out["depth"] / out["acc"].clamp(min=1e-6)
    assert (depth[out["acc"] > 0.1] > 0).all()
    out["rgb"].sum().backward()
    assert m.table.grad is None or torch.isfinite(m.table.grad).all()
    assert math.isfinite(float(m.offsets.grad.abs().sum()))


def test_shell_keeps_only_tube_quads_and_fixes_its_vertices():
    s = ContractedSpace([0.0, 0.0, 0.0], 1.0, 8, 2, 8.0)  # grid 12: shell cells 0, 1 and 10, 11
    g = s.res
    mask = s.quad_mask().reshape(3, g, g, g)
    # inside the box (quad centres within it) every quad is kept
    assert bool(mask[:, 3:8, 3:8, 3:8].all())
    # in the +x slab of the shell (cell x = 10, away from its edges): quads across x (axis 0)
    # stay -- constant radius -- and the radial ones (axes 1 and 2) go
    assert bool(mask[0, 10, 4:7, 4:7].all())
    assert not bool(mask[1, 10, 4:7, 4:7].any()) and not bool(mask[2, 10, 4:7, 4:7].any())
    # only box cells may move their vertex
    df = s.deformable().reshape(g, g, g)
    assert bool(df[2:10, 2:10, 2:10].all()) and int(df.sum()) == 8 ** 3
    assert BoxSpace([0.0, 0.0, 0.0], 1.0, 4).quad_mask() is None


def test_model_with_shell_tubes_never_hits_a_radial_shell_quad():
    space = ContractedSpace([0.0, 0.0, 0.0], 1.0, 8, 2, 8.0)
    m = FeatureMesh(ModelConfig(resolution=8, feature_dim=4, hidden=8, init_opacity=0.05, shell_tubes=True),
                    space=space)
    R = 128
    o = torch.tensor([[0.2, 0.1, 3.0]]).repeat(R, 1)
    d = torch.nn.functional.normalize(torch.randn(R, 3, generator=torch.Generator().manual_seed(0)) * 0.5
                                      + torch.tensor([0.0, 0.0, -1.0]), dim=-1)
    out = m.render(o, d, torch.zeros(3), continuous=True, binary=False)
    quad = out["hit_qt"] // 2
    assert out["hits"] > R and bool(m.quad_ok[quad].all())
    assert int(m.fixed_cells.numel()) == space.res ** 3 - 8 ** 3


def test_a_linear_margin_keeps_the_object_cells_and_world_planes_flat():
    # object cube half 1 with 8 cells, linear region half 2 with 2 margin cells per side, shell 2
    sp = ContractedSpace([0.0, 0.0, 0.0], 2.0, inner=8, shell=2, far=8.0, object_half=1.0, margin=2)
    assert sp.res == 8 + 4 + 4
    # hand values: the object cube's faces at u = M + K and M + K + N; the region's at M and res - M
    u = sp.to_grid(torch.tensor([[0.0, 0.0, 0.0], [1.0, -1.0, 0.5], [2.0, -2.0, 1.5]]))
    assert torch.allclose(u, torch.tensor([[8.0, 8.0, 8.0], [12.0, 4.0, 10.0], [14.0, 2.0, 13.0]]), atol=1e-5)
    x = torch.randn(400, 3) * 3
    x = x[(x.abs().amax(-1) < 15.0)]
    assert torch.allclose(sp.to_world(sp.to_grid(x)), x, atol=1e-3)
    # a world plane inside one block of the region maps to a grid plane: points of x + y = 1.5,
    # 1 < x, y < 2 (the margin block on +x, +y) have u_x + u_y constant
    t = torch.rand(50, 1) * 0.5
    pts = torch.cat([1.0 + t, 0.5 - t + 1.0, torch.rand(50, 1) * 1.8 - 0.9], 1)
    u = sp.to_grid(pts)
    assert torch.allclose(u[:, 0] + u[:, 1], (u[0, 0] + u[0, 1]).expand(50), atol=1e-4)
    assert sp.deformable().reshape(16, 16, 16)[2:14, 2:14, 2:14].all()
    assert not sp.deformable().reshape(16, 16, 16)[1].any()
    assert space_from_dict(sp.to_dict()).to_dict() == sp.to_dict()
    half = sp.with_resolution(4)
    assert (half.inner, half.margin, half.shell, half.res) == (4, 1, 1, 8)


def test_margin_segments_are_exact_pieces_of_the_world_ray():
    sp = ContractedSpace([0.0, 0.0, 0.0], 2.0, inner=8, shell=2, far=8.0, object_half=1.0, margin=2,
                         chords_before=4)
    o = torch.tensor([[5.0, 0.3, -0.2], [1.5, 1.8, 0.1]])
    d = torch.nn.functional.normalize(torch.tensor([[-1.0, -0.1, 0.05], [-0.3, -1.0, 0.0]]), dim=-1)
    seg = sp.segments(o, d)
    live = (seg.tf > seg.tn).nonzero()[:, 0]
    assert live.numel() > 8
    for p in live.tolist():
        r = int(seg.ray[p])
        ends = [sp.to_world((seg.og[p] + t * seg.dg[p])[None])[0] for t in (seg.tn[p], 0.5 * (seg.tn[p] + seg.tf[p]))]
        off = ends[1] - o[r]
        perp = off - (off * d[r]).sum() * d[r]
        inside = ((ends[1] - sp.centre).abs().amax() <= sp.half + 1e-4)
        if inside:  # the linear region's pieces are exact: the midpoint lies on the ray
            assert perp.norm().item() < 1e-4
    # pieces are contiguous and in depth order along each ray
    for r in range(2):
        pts = [seg.og[p] + seg.tn[p] * seg.dg[p] for p in live.tolist() if int(seg.ray[p]) == r]
        dist = [float(((sp.to_world(q[None])[0] - o[r]) * d[r]).sum()) for q in pts]
        assert dist == sorted(dist)


def test_tube_mode_hits_the_shell_where_the_world_ray_crosses_each_tube_cube():
    sp = ContractedSpace([0.0, 0.0, 0.0], 1.0, 8, 4, 8.0, chords_before=4, tubes=True)
    torch.manual_seed(0)
    m = FeatureMesh(ModelConfig(resolution=8, feature_dim=4, hidden=8, init_opacity=0.3, shell_tubes=True), space=sp)
    o = torch.tensor([[5.0, 0.3, 0.2], [0.2, -0.1, 0.0], [3.0, 3.0, -2.5]])
    d = torch.nn.functional.normalize(torch.tensor([[-1.0, 0.05, 0.02], [0.3, 1.0, 0.2], [-0.2, -1.0, 0.9]]), dim=-1)
    h = m.trace_rays(o, d, m.occupancy)
    t, _, _, pos, _ = m.hit_fields(h.qt, h.cell, h.seg, h.segments, o, d, False, False)
    x = o[h.ray] + t[:, None] * d[h.ray]  # the world point at the hit's distance along its ray
    u = sp.to_grid(x)
    radius = (x - sp.centre).abs().amax(-1) / sp.half
    shell = radius > 1.0 + 1e-4
    assert shell.sum() >= 8  # both rays cross several tubes (the second from inside the box)
    tubes = sp.tube_radii()
    # every shell hit lies on a tube cube, where the grid point of the hit is (exact, no chord error)
    assert ((radius[shell, None] - tubes[None]).abs().amin(1) < 1e-4).all()
    assert torch.allclose(u[shell], pos[shell], atol=2e-3)
    # and on no radial quad
    axis = h.qt // 2 // sp.res ** 3
    own = (x[shell] - sp.centre).abs().gather(1, axis[shell, None])[:, 0] / sp.half
    assert torch.allclose(own, radius[shell], atol=1e-4)
