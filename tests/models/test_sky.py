"""The sky cube (models/sky): exit points, lattice reads, its baked quads, and a model whose empty
grid shows nothing but the sky."""

import torch

from heritage_nerf.models import sky as sk
from heritage_nerf.models.feature_mesh import FeatureMesh, ModelConfig
from heritage_nerf.models.space import ContractedSpace


def test_exit_points_by_hand():
    c = torch.tensor([1.0, 2.0, 3.0])
    o = torch.tensor([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0], [2.0, 2.0, 3.0], [1.0, 2.0, 3.0]])
    d = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [0.6, 0.8, 0.0]])
    face, s, t, dist = sk.exit_points(c, 4.0, o, d)
    # +x: face 1, at the face's centre, 4 away; -z: face 4 (s along x, t along y)
    assert face.tolist() == [1, 4, 4, 3]
    assert torch.allclose(s[:3], torch.tensor([0.5, 0.5, 0.625]))
    assert torch.allclose(t[:3], torch.tensor([0.5, 0.5, 0.5]))
    # along (0.6, 0.8, 0): +y's plane first, after 4 / 0.8 = 5, x there 3 / 4 of the way out
    assert torch.allclose(dist, torch.tensor([4.0, 4.0, 4.0, 5.0]))
    assert torch.allclose(s[3], torch.tensor(0.5)) and torch.allclose(t[3], torch.tensor((0.75 + 1) / 2))


def test_face_point_inverts_exit_points():
    g = torch.Generator().manual_seed(0)
    d = torch.nn.functional.normalize(torch.randn(200, 3, generator=g), dim=-1)
    o = torch.zeros(200, 3)
    face, s, t, dist = sk.exit_points(torch.zeros(3), 1.0, o, d)
    assert torch.allclose(sk.face_point(face, s, t), o + dist[:, None] * d, atol=1e-5)


def test_lattice_reads_bilinear_and_quantised():
    sky = sk.Sky(torch.zeros(3), 1.0, nodes=3, features=2)
    with torch.no_grad():
        sky.logits.zero_()
        sky.logits[2, 0, 0] = torch.tensor([2.0, -1.0])  # face 2, row t=0, column s=0
    f = sky.at(torch.tensor([2, 2, 3]), torch.tensor([0.0, 0.25, 0.0]), torch.tensor([0.0, 0.0, 0.0]))
    corner = torch.sigmoid(torch.tensor([2.0, -1.0]))
    assert torch.allclose(f[0], corner)
    assert torch.allclose(f[1], 0.5 * corner + 0.5 * 0.5)  # halfway to the next lattice point
    assert torch.allclose(f[2], torch.tensor([0.5, 0.5]))  # another face: untouched
    q = sky.at(torch.tensor([2]), torch.tensor([0.0]), torch.tensor([0.0]), quantize=True)
    assert torch.allclose(q[0], torch.round(corner * 255) / 255)


def test_baked_texels_are_the_lattice():
    torch.manual_seed(0)
    sky = sk.Sky(torch.tensor([0.5, 0.0, 0.0]), 2.0, nodes=9)
    with torch.no_grad():
        sky.logits.normal_()
    k = sk.quads_per_side(9, 5)
    assert k == 2
    corners, fab = sk.face_quads(sky, k)
    texels = sk.bake_texels(sky, k, 5)
    assert corners.shape == (24, 4, 3) and texels.shape == (24, 5, 5, 8)
    lat = torch.round(sky.lattice() * 255).clamp(0, 255)
    lat[..., 0] = lat[..., 0].clamp(min=1)
    # quad (face 3, column 1, row 0) holds lattice columns 4..8, rows 0..4 of face 3
    q = int(((fab[:, 0] == 3) & (fab[:, 1] == 1) & (fab[:, 2] == 0)).nonzero()[0, 0])
    assert torch.equal(texels[q].long(), lat[3, 0:5, 4:9].long())
    # its corners lie on the face y = +half (axis 1, side +; s along z, t along x): V00 at
    # s = 0.5 (z = 0), t = 0 (x = centre - half)
    assert torch.allclose(corners[q, :, 1], torch.full((4,), 2.0, dtype=torch.float64))
    assert torch.allclose(corners[q, 0], torch.tensor([-1.5, 2.0, 0.0], dtype=torch.float64))


def test_quads_per_side_put_the_lattice_on_texel_centres():
    # 9 points (8 steps) per face side: P 5 -> 2 quads (8 texel steps), P 17 -> 1 (16), P 7 -> 4 (24)
    assert [sk.quads_per_side(9, p) for p in (5, 17, 7, 10)] == [2, 1, 4, 8]
    assert sk.quads_per_side(34, 5) == 33 // 4 + 1  # lcm too large: the fewest that hold 33 steps
    torch.manual_seed(1)
    sky = sk.Sky(torch.zeros(3), 1.0, nodes=9)
    with torch.no_grad():
        sky.logits.normal_()
    tex = sk.bake_texels(sky, 4, 7).float() / 255  # [6 * 16, 7, 7, 8]; quad (f, a, b) = f * 16 + b * 4 + a
    # lattice point (row 3, column 6) of face 5, at s = 3/4, t = 3/8: quad a = 2 (its right edge), b = 1,
    # texel k = 6, l = 3
    want = sky.lattice()[5, 3, 6]
    assert torch.allclose(tex[5 * 16 + 1 * 4 + 2, 3, 6], want, atol=0.5 / 255)


def _empty_model(sky: int) -> FeatureMesh:
    space = ContractedSpace(torch.zeros(3), 1.0, inner=8, shell=2, far=4.0)
    m = FeatureMesh(ModelConfig(resolution=8, sky=sky, patch=5), space=space)
    m.occupancy.zero_()  # nothing in the grid: every ray ends on the sky
    return m


def test_empty_grid_shows_the_sky():
    torch.manual_seed(0)
    m = _empty_model(sky=5)
    assert m.sky is not None and m.sky.half == 4.0
    with torch.no_grad():
        m.sky.logits.normal_()
    d = torch.nn.functional.normalize(torch.randn(64, 3), dim=-1)
    o = torch.zeros(64, 3) + 0.1
    with torch.no_grad():
        want = m.colour_mlp.rgb(m.sky.features(o, d), d)
        out = m.render(o, d, torch.tensor([1.0, 0.0, 0.0]))
        win = m.render(o, d, torch.tensor([1.0, 0.0, 0.0]), early_stop=True, continuous=False)
    assert torch.allclose(out["rgb"], want, atol=1e-6)
    assert torch.allclose(out["rgb_binary"], want, atol=1e-6)
    assert torch.allclose(win["rgb_binary"], want, atol=1e-6)
    assert float(out["acc_binary"].abs().max()) == 0.0  # coverage stays the mesh's


def test_sky_gets_gradients_and_only_on_contracted_spaces():
    m = _empty_model(sky=3)
    d = torch.nn.functional.normalize(torch.randn(16, 3), dim=-1)
    out = m.render(torch.zeros(16, 3), d, torch.zeros(3), continuous=False, supersample=1)
    out["rgb_binary"].sum().backward()
    assert m.sky.logits.grad is not None and float(m.sky.logits.grad.abs().sum()) > 0
    assert FeatureMesh(ModelConfig(resolution=8, sky=3), torch.zeros(3), 1.0).sky is None  # a box: no sky
    assert _empty_model(sky=0).sky is None


def test_mean_colour_averages_the_decoded_lattice():
    from heritage_nerf.models.mlps import ColourMLP

    torch.manual_seed(2)
    sky = sk.Sky(torch.zeros(3), 3.0, nodes=3)
    mlp = ColourMLP(8, 16, 2)
    with torch.no_grad():
        sky.logits.normal_()
        f = sky.lattice()
        # lattice point (row 0, column 2) of face 0 (-x): s = 1 (y = +1), t = 0 (z = -1)
        d = torch.nn.functional.normalize(torch.tensor([[-1.0, 1.0, -1.0]]), dim=-1)
        one = mlp.rgb(f[0, 0, 2][None], d)[0]
        m = sk.mean_colour(sky, mlp)
    assert m.shape == (3,) and bool(((m >= 0) & (m <= 1)).all())
    # face 0's lattice, row-major: its third point (row 0, column 2) is the corner above
    s = torch.tensor([0, 0.5, 1] * 3)
    t = torch.tensor([0.0, 0, 0, 0.5, 0.5, 0.5, 1, 1, 1])
    pts = sk.face_point(torch.zeros(9, dtype=torch.long), s, t)
    assert torch.allclose(pts[2], torch.tensor([-1.0, 1.0, -1.0]))
    with torch.no_grad():
        face0 = mlp.rgb(f[0].reshape(9, 8), torch.nn.functional.normalize(pts, dim=-1))
    assert torch.allclose(face0[2], one)
    # the mean over all 6 faces, each face's points in the same row-major order
    faces = torch.arange(6).repeat_interleave(9)
    allp = sk.face_point(faces, s.repeat(6), t.repeat(6))
    with torch.no_grad():
        want = mlp.rgb(f.reshape(54, 8), torch.nn.functional.normalize(allp, dim=-1)).mean(0)
    assert torch.allclose(m, want, atol=1e-6)
