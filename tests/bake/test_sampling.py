"""bake/sampling and the lattice visibility: which sub-pixels are traced, how big a quad looks,
the stride rule, and the fast (terminated, lattice) visibility against its references (the full
trace of every hit; every sub-pixel of every camera)."""

from __future__ import annotations

import math

import torch

from heritage_nerf.bake import sampling
from heritage_nerf.bake.visibility import find_visible, first_opaque, look_at, opaque_grid, search_grid
from heritage_nerf.functional.rays import pixel_grid
from heritage_nerf.models.feature_mesh import FeatureMesh, ModelConfig
from heritage_nerf.models.views import Camera, camera_ray_batch


def _model(seed=0, n=8, patch=5) -> FeatureMesh:
    torch.manual_seed(seed)
    m = FeatureMesh(ModelConfig(resolution=n, feature_dim=4, hidden=8, patch=patch), centre=[0.0, 0.0, 0.0], half=1.0)
    with torch.no_grad():
        m.offsets.uniform_(-0.45, 0.45)
        m.table.normal_(0, 2.0)
        m.opacity_mlp.layers[-1].bias.fill_(0.0)
    m.requires_grad_(False)
    m.occupancy_binary = torch.ones(m.res ** 3, dtype=torch.bool)
    return m


def _cam(size=40, f=50.0, eye=(0.3, -0.2, 3.0)) -> Camera:
    return Camera(look_at(torch.tensor(eye), torch.zeros(3)), torch.tensor([f, f, size / 2, size / 2]), size, size)


def test_lattice_is_a_subset_of_the_training_subpixels():
    cam = Camera(torch.eye(4), torch.tensor([30.0, 30.0, 11.0, 7.0]), 11, 7)
    full = pixel_grid(7, 11, None, 2)  # what the binary model renders
    one = sampling.lattice_uv(cam, 2, 1)
    assert one.shape == full.shape and torch.equal(torch.unique(one, dim=0), torch.unique(full, dim=0))
    for k in (2, 3, 5, 30):
        lat = sampling.lattice_uv(cam, 2, k)
        assert lat.shape[0] == sampling.lattice_size(cam, 2, k) > 0
        assert (torch.cdist(lat, full).amin(1) < 1e-6).all()  # every lattice point is a sub-pixel
    # the main lattice leaves out the pilot's points: together they are the finer lattice, once
    for fine, pilot in ((1, 3), (2, 4), (1, 30), (2, 5)):
        main = sampling.lattice_uv(cam, 2, fine, skip=pilot)
        assert main.shape[0] == sampling.lattice_size(cam, 2, fine, skip=pilot)
        both = torch.cat([main, sampling.lattice_uv(cam, 2, pilot)])
        want = sampling.lattice_uv(cam, 2, fine)
        if fine == 1:  # every pilot point is a sub-pixel
            assert both.shape == want.shape and torch.equal(torch.unique(both, dim=0), torch.unique(want, dim=0))
        assert torch.unique(main, dim=0).shape[0] == main.shape[0]
        assert (torch.cdist(main, sampling.lattice_uv(cam, 2, pilot)).amin(1) > 1e-6).all()
    # stride 3 takes sub-pixel columns 1, 4, 7, ... : pixel positions 0.75, 2.25, 3.75, ...
    assert sampling.lattice_uv(cam, 2, 3)[:3, 0].tolist() == [0.75, 2.25, 3.75]
    o, d = sampling.lattice_rays(cam, 2, 1)
    o2, d2 = camera_ray_batch(cam, None, 2)
    assert torch.allclose(torch.unique(d, dim=0), torch.unique(d2, dim=0), atol=1e-6)
    assert sampling.pilot_stride(cam, 2, rays=10 ** 6) == 1 and sampling.pilot_stride(cam, 2, rays=77) == 2


def test_projected_area_by_hand():
    cam = Camera(torch.eye(4), torch.tensor([100.0, 80.0, 50.0, 50.0]), 100, 100)
    # a unit square facing the camera at depth 2: 50 x 40 pixels
    sq = torch.tensor([[[0.0, 0.0, -2.0], [1.0, 0.0, -2.0], [1.0, 1.0, -2.0], [0.0, 1.0, -2.0]]])
    assert sampling.projected_area(sq, cam).item() == 2000.0
    # tilted 60 degrees about the x axis: half the height, and farther along its far edge
    tilt = sq.clone()
    tilt[0, 2:, 1] = 0.5
    tilt[0, 2:, 2] = -2.0 - math.sqrt(3) / 2
    a = sampling.projected_area(tilt, cam).item()
    assert 0 < a < 2000.0 * 0.5
    # edge-on: no area; a corner behind the camera: infinite
    flat = sq.clone()
    flat[0, :, 1] = 0.0
    flat[0, 2:, 2] = -3.0
    assert sampling.projected_area(flat, cam).item() == 0.0
    behind = sq.clone()
    behind[0, 0, 2] = 1.0
    assert sampling.projected_area(behind, cam).item() == math.inf


def test_choose_stride_rule():
    a = torch.full((100,), 64.0)  # quads 8 px on a side: 2 lattice points per side at 4 px
    assert sampling.choose_stride(a, 2, 50) == 8  # 4 px = 8 sub-pixels
    assert sampling.choose_stride(a, 2, 5) == 5  # never coarser than the pilot
    assert sampling.choose_stride(torch.full((100,), 0.5), 2, 50) == 1  # sub-pixel quads: every sub-pixel
    assert sampling.choose_stride(a[:10], 2, 50) == 1  # too few hits to judge
    # the 10 % quantile of the area-weighted sizes decides: 15 % of the image in 1-px quads
    mix = torch.cat([torch.full((15,), 1.0), torch.full((85,), 400.0)])
    assert sampling.choose_stride(mix, 2, 50) == 1


def test_terminated_first_opaque_equals_the_full_trace():
    for seed in (0, 1, 2):
        m = _model(seed=seed)
        g = torch.Generator().manual_seed(seed)
        R = 4000
        o = torch.randn(R, 3, generator=g) * 0.3 + torch.tensor([0.0, 0.0, 3.0])
        tgt = (torch.rand(R, 3, generator=g) - 0.5) * 1.8
        d = tgt - o
        d = d / d.norm(dim=-1, keepdim=True)
        fast, hit_fast, _ = first_opaque(m, o, d, terminate=True)
        ref, hit_ref, _ = first_opaque(m, o, d, terminate=False)
        assert torch.equal(fast, ref)
        assert 0.05 < (ref >= 0).float().mean() < 0.95
        assert hit_fast.numel() < hit_ref.numel()  # the walk behind the surface was skipped
        assert bool(torch.isin(hit_fast, hit_ref).all())
        # the grid cut to the cells of opaque-capable quads changes nothing (a mostly clear field,
        # so that the cut is real)
        with torch.no_grad():
            n1 = m.res + 1  # corners x >= half get zero features: one clear opacity there
            m.table.reshape(n1, n1, n1, -1)[n1 // 2:] = 0
            zero = m.opacity_mlp(torch.zeros(1, m.table.shape[1]))[0, 0]
            m.opacity_mlp.layers[-1].bias -= zero + 0.05  # opacity 0.49 in the zero half (clear)
        grid, n_quads = opaque_grid(m, m.cfg.patch)
        assert grid.sum() < 0.8 * search_grid(m).sum() and n_quads > 0
        ref, _, _ = first_opaque(m, o, d, terminate=False)
        cut, _, _ = first_opaque(m, o, d, occupancy=grid)
        assert torch.equal(cut, ref) and (ref >= 0).any()


def test_lattice_visibility_against_every_subpixel():
    m = _model(seed=4, n=6)
    cams = [_cam(160, 200.0, eye) for eye in ((0.3, -0.2, 3.0), (2.5, 1.0, 1.0), (-1.0, 2.5, -1.2))]
    full = find_visible(m, cams, 2, full=True, min_component=0)
    fast = find_visible(m, cams, 2, min_component=0, opaque=False)
    cut = find_visible(m, cams, 2, min_component=0, opaque=True)
    assert torch.equal(fast.kept, cut.kept) and fast.strides == cut.strides
    assert full.rays == full.rays_full == 3 * 160 * 160 * 4
    # quads of a 6^3 grid are ~20 px wide in these views: a coarse lattice suffices
    assert min(fast.strides) > 1 and fast.rays < full.rays / 4
    assert bool(torch.isin(fast.kept, full.kept).all())  # every kept quad is a sub-pixel's first opaque
    # what is lost: sub-pixels whose first opaque quad the lattice missed (a random field has
    # many small, ragged visible pieces; trained surfaces lose less, see benchmarks/results.md)
    lost = covered = 0
    for c in cams:
        first, _, _ = first_opaque(m, *camera_ray_batch(c, None, 2))
        covered += int((first >= 0).sum())
        lost += int(((first >= 0) & ~torch.isin(first, fast.kept)).sum())
    assert covered > 0.2 * full.rays and lost / covered < 0.02, (lost, covered)
    done = []
    find_visible(m, cams, 2, progress=lambda d, n: done.append((d, n)))
    fractions = [d / n for d, n in done]
    assert done[-1][0] == done[-1][1] and fractions == sorted(fractions) and len(done) >= 3


def test_extra_views_only_extend_pieces_training_views_see():
    m = _model(seed=5, n=6)
    front = [_cam(80, 100.0, (0.2, 0.1, 3.0))]
    back = [_cam(80, 100.0, (0.2, 0.1, -3.0))]
    alone = find_visible(m, front, 2, min_component=0)
    both = find_visible(m, front, 2, extra=back, min_component=0)
    assert both.first_opaque > alone.first_opaque and both.extra_only > 0
    kept_by_extra = both.first_opaque - both.pruned.unseen_quads - alone.first_opaque
    assert both.kept.numel() == alone.kept.numel() + kept_by_extra
    assert both.kept.numel() + both.pruned.unseen_quads == both.first_opaque


def test_no_kept_quad_stands_in_front_of_what_the_model_shows_a_training_camera():
    from heritage_nerf.models.space import ContractedSpace

    torch.manual_seed(3)
    space = ContractedSpace([0.0, 0.0, 0.0], 1.0, 6, 2, 4.0)
    m = FeatureMesh(ModelConfig(resolution=6, feature_dim=4, hidden=8, patch=3), space=space)
    with torch.no_grad():
        m.offsets.uniform_(-0.45, 0.45)
        m.table.normal_(0, 2.0)
        m.opacity_mlp.layers[-1].bias.fill_(0.0)  # about half the space opaque
    m.requires_grad_(False)
    m.occupancy_binary = torch.ones(m.res ** 3, dtype=torch.bool)
    # cameras in the shell looking at the box: each one's shell stretch before the box is
    # never traced by the model, and the other cameras see it beyond the box
    cams = [_cam(24, 30.0, (2.5 * math.cos(a), 2.5 * math.sin(a), 0.3)) for a in (0.0, 2.1, 4.2)]
    vis = find_visible(m, cams, 1, min_component=0, full=True)
    assert vis.occluding > 0  # the situation arises
    assert vis.kept.numel() + vis.occluding + vis.pruned.unseen_quads == vis.first_opaque
    kept = torch.zeros(3 * m.res ** 3, dtype=torch.bool)
    kept[vis.kept] = True
    whole = space.whole_rays()
    for cam in cams:
        o, d = sampling.lattice_rays(cam, 1, 1)
        own, _, _ = first_opaque(m, o, d)
        m.space = whole
        try:
            seen, _, _ = first_opaque(m, o, d)
        finally:
            m.space = space
        front = (seen >= 0) & (seen != own)
        assert front.any() and not kept[seen[front]].any()  # what stood in front is gone
