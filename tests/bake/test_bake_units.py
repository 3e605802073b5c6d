"""bake/: atlas layout and UVs, OBJ bytes, texel points and packing, visibility, on small cases.

The texel and visibility rules are checked against the model itself (FeatureMesh._texel_points
and FeatureMesh.render with quantize=True) on an untrained model with random offsets and a
random table, so that opacity varies from hit to hit.
"""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from heritage_nerf.bake import atlas
from heritage_nerf.bake.mesh import mesh_bytes, parse_mesh
from heritage_nerf.bake.obj import obj_bytes, quad_faces
from heritage_nerf.bake.textures import bake_patches, pack_features, rgba_png, snap, texel_coords, texel_points
from heritage_nerf.bake.visibility import candidate_mask, first_opaque, look_at, sphere_cameras
from heritage_nerf.functional import quads
from heritage_nerf.models.feature_mesh import FeatureMesh, ModelConfig
from heritage_nerf.models.views import Camera
from heritage_nerf.render.asset import page_quads, parse_obj


# ------------------------------------------------------------------ atlas
def test_pages_split_when_full():
    pages = atlas.plan_pages(1000, patch=17, page=17 * 10)  # 100 patches a page
    assert [p.count for p in pages] == [100] * 10 and all(p.width == p.height == 170 for p in pages)
    last = atlas.plan_pages(1005, 17, 170)[-1]
    assert (last.index, last.first, last.count, last.cols, last.rows) == (10, 1000, 5, 3, 2)
    assert (last.width, last.height) == (51, 34)
    assert atlas.plan_pages(0, 17, 4096) == []
    with pytest.raises(ValueError):
        atlas.plan_pages(1, 17, 16)


def test_uvs_reach_the_nearest_texel():
    P = 5
    pg = atlas.plan_pages(7, P, 64)[0]  # 3 x 3 slots
    uv = atlas.corner_uvs(pg)  # [7, 4, 2]
    origins = atlas.patch_origins(pg)
    g = np.random.default_rng(0)
    for q in range(7):
        s, t = g.random(50), g.random(50)
        # UVs are bilinear = affine on each triangle in (s, t); on T0 (s >= t): V00 + s(V10-V00) + t(V11-V10)
        u = uv[q, 0] + s[:, None] * (uv[q, 1] - uv[q, 0]) + t[:, None] * (uv[q, 2] - uv[q, 1])
        col = np.floor(u[:, 0] * pg.width).astype(int)
        row = np.floor((1 - u[:, 1]) * pg.height).astype(int)
        assert (col == origins[q, 0] + np.round(s * (P - 1))).all()
        assert (row == origins[q, 1] + np.round(t * (P - 1))).all()


def test_page_image_places_patches_row_major():
    P = 3
    pg = atlas.plan_pages(5, P, 64)[0]  # cols 3, rows 2
    patches = np.arange(5, dtype=np.uint8)[:, None, None, None].repeat(P, 1).repeat(P, 2) + 1
    img = atlas.page_image(pg, patches)
    assert img.shape == (6, 9, 1)
    assert img[0, 0, 0] == 1 and img[0, 3, 0] == 2 and img[0, 8, 0] == 3 and img[3, 0, 0] == 4
    assert img[5, 5, 0] == 5 and img[5, 6, 0] == 0  # the unused slot is empty


# ------------------------------------------------------------------ OBJ
def test_obj_layout_parses_back():
    g = np.random.default_rng(1)
    pos, uv = g.random((3, 4, 3)) * 2 - 1, g.random((3, 4, 2))
    pos[1, 0] = pos[0, 1]  # quads 0 and 1 share a corner: written once
    pos[2, 3] = pos[0, 2]
    data = obj_bytes(pos, uv, ["a comment"])
    assert data.startswith(b"# a comment\n")
    v, vt, faces = parse_obj(data)
    assert v.shape == (10, 3) and vt.shape == (12, 2)
    np.testing.assert_allclose(vt, uv.reshape(-1, 2), atol=1e-6)
    assert (faces[..., 1] == quad_faces(3)).all()  # every quad corner has its own UV
    # each face corner's position is the quad corner it stands for
    np.testing.assert_allclose(v[faces[..., 0]], pos.reshape(-1, 3)[quad_faces(3)], atol=1e-5)
    assert quad_faces(1).tolist() == [[0, 1, 2], [0, 2, 3]]  # T0 = (V00, V10, V11), T1 = (V00, V11, V01)
    trimesh = pytest.importorskip("trimesh")
    mesh = trimesh.load(io.BytesIO(data), file_type="obj", process=False)  # splits per (v, vt) pair
    assert mesh.vertices.shape == (12, 3) and mesh.faces.shape == (6, 3)
    np.testing.assert_allclose(mesh.vertices[mesh.faces], pos.reshape(-1, 3)[quad_faces(3)], atol=1e-5)


# ------------------------------------------------------------------ binary mesh (format 2)
def test_mesh_layout_by_hand():
    # two unit quads side by side share an edge: 6 distinct corners, 4 indices each
    pos = np.array([[[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]],
                    [[1.0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0]]])
    data, nv = mesh_bytes(pos)
    assert nv == 6 and len(data) == 6 * 12 + 2 * 16
    v = np.frombuffer(data, "<f4", count=18).reshape(6, 3)
    index = np.frombuffer(data, "<u4", offset=72).reshape(2, 4)
    assert index[0, 1] == index[1, 0] and index[0, 2] == index[1, 3]  # the shared edge, once
    np.testing.assert_array_equal(v[index], pos)
    np.testing.assert_array_equal(parse_mesh(data, 2, 6), pos)
    assert mesh_bytes(np.zeros((0, 4, 3))) == (b"", 0)


def test_mesh_uvs_are_the_atlas_rule():
    # page of 3 quads with 4-texel patches: 2 columns, 2 rows (8 x 8 texels); quad 2 is at (0, 4)
    pg = atlas.plan_pages(3, 4, 64)[0]
    g = np.random.default_rng(3)
    pos = g.random((3, 4, 3))
    data, nv = mesh_bytes(pos)
    page = {"mesh": "m", "vertices": nv, "quads": 3, "width": pg.width, "height": pg.height}
    corners, uvs = page_quads(page, 4, data)
    np.testing.assert_allclose(corners, pos, atol=1e-7)
    np.testing.assert_allclose(uvs, atlas.corner_uvs(pg))
    assert (pg.width, pg.height) == (8, 8)
    np.testing.assert_allclose(uvs[2, 0], [0.5 / 8, 1 - 4.5 / 8])  # V00 of quad 2: texel (0, 4)
    np.testing.assert_allclose(uvs[2, 2], [3.5 / 8, 1 - 7.5 / 8])  # V11: texel (3, 7)


@pytest.mark.parametrize("cut, message", [(1, "bytes"), (0, None)])
def test_mesh_size_must_match_the_counts(cut, message):
    data, nv = mesh_bytes(np.random.default_rng(0).random((2, 4, 3)))
    if message:
        with pytest.raises(ValueError, match=message):
            parse_mesh(data[:-cut], 2, nv)
    else:
        assert parse_mesh(data, 2, nv).shape == (2, 4, 3)


def test_mesh_is_a_fifth_of_the_obj_text():
    # a 40 x 40 sheet of grid quads (shared corners), UVs of the atlas: binary vs OBJ text
    n = 40
    ij = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2).astype(float)
    st = atlas.CORNER_ST
    pos = np.concatenate([(ij[:, None, :] + st[None]) * 0.01, np.zeros((n * n, 4, 1))], -1)
    pg = atlas.plan_pages(n * n, 5, 4096)[0]
    binary, _ = mesh_bytes(pos)
    text = obj_bytes(pos, atlas.corner_uvs(pg))
    assert len(binary) * 5 < len(text)  # 6x at this sheet's short indices, more on real scenes


# ------------------------------------------------------------------ textures
def _model(seed=0, n=6, patch=5) -> FeatureMesh:
    torch.manual_seed(seed)
    m = FeatureMesh(ModelConfig(resolution=n, feature_dim=4, hidden=8, patch=patch), centre=[0.0, 0.0, 0.0], half=1.0)
    with torch.no_grad():
        m.offsets.uniform_(-0.45, 0.45)
        m.table.normal_(0, 2.0)
        m.opacity_mlp.layers[-1].bias.fill_(0.0)
    m.requires_grad_(False)
    m.occupancy_binary = torch.ones(n ** 3, dtype=torch.bool)
    return m


def test_opaque_capable_reads_the_texels_the_bake_stores():
    # FeatureMesh.opaque_capable (models may not import bake) walks the same P x P texel points
    # as bake/textures.patch_points: a quad is opaque-capable iff one of its baked texels is opaque
    from heritage_nerf.bake.textures import patch_points

    m = _model(seed=4)
    ids = candidate_mask(torch.ones(m.res ** 3, dtype=torch.bool), m.res).nonzero()[:, 0]  # every valid quad
    cell, frac = patch_points(m, ids, 5)
    alpha = m.alpha_at(cell, frac).reshape(-1, 25)
    for thr in (0.45, 0.5, 0.55):  # this model's opacities lie in [0.23, 0.62]
        want = (alpha > thr).any(1)
        assert 0 < int(want.sum()) < want.numel()  # some quads each way
        assert torch.equal(m.opaque_capable(ids, thr, chunk=1000), want)


def test_texel_points_are_the_models():
    m = _model()
    n = m.res
    g = torch.Generator().manual_seed(0)
    # valid quads only (c_u, c_v <= N-2): an invalid one names corner cells outside the grid, whose
    # offsets would be read from beyond the table (a different answer on every run)
    axis = torch.randint(0, 3, (500,), generator=g)
    c = torch.randint(0, n - 1, (500, 3), generator=g)
    c[torch.arange(500), axis] = torch.randint(0, n, (500,), generator=g)
    qt = 2 * (axis * n ** 3 + quads.flat_index(c, n)) + torch.randint(0, 2, (500,), generator=g)
    b1, b2 = torch.rand(500, generator=g), torch.rand(500, generator=g)
    want_cell, want_frac = m._texel_points(qt, b1, b2)
    s, t = snap(*quads.quad_st(qt % 2, b1, b2), m.cfg.patch)
    cell, frac = texel_points(m, qt // 2, s, t)
    # Same maths in another op order: torch's vectorised and scalar loops (FMA or not, chosen by
    # memory alignment) may differ in the last bit, which moves a point sitting on a cell face
    # into the neighbouring cell, or a coordinate sitting on a rounding boundary to the next
    # texel (seen in about 0.2 % of these random points on some runs). Compare the points, and
    # allow that rare last-bit case; a real disagreement would move most of them.
    diff = (cell.double() + frac.double() - want_cell.double() - want_frac.double()).abs().amax(-1)
    assert (diff < 1e-5).float().mean() >= 0.99, f"{int((diff >= 1e-5).sum())} of {len(diff)} points differ"


def test_texel_coords_are_row_major():
    s, t = texel_coords(3)
    assert s.tolist() == [0, 0.5, 1] * 3 and t.tolist() == [0] * 3 + [0.5] * 3 + [1] * 3


def test_pack_features_rules():
    occ = torch.tensor([[True, False], [True, True]])
    f = torch.tensor([[[0, 5, 6, 7, 8, 9, 10, 11]] * 2, [[3, 1, 1, 1, 1, 1, 1, 1], [255] * 8]], dtype=torch.uint8)
    f0, f1 = pack_features(occ, f)
    assert f0[0, 0].tolist() == [1, 5, 6, 7] and f1[0, 0].tolist() == [8, 9, 10, 11]  # R clamped to 1
    assert f0[0, 1].tolist() == [0, 0, 0, 0] and f1[0, 1].tolist() == [0, 0, 0, 0]  # empty: zeros
    assert f0[1, 0, 0] == 3 and f0[1, 1].tolist() == [255] * 4
    png = rgba_png(np.ascontiguousarray(f0))
    from PIL import Image

    assert np.array_equal(np.asarray(Image.open(io.BytesIO(png))), f0)


def test_bake_patches_match_the_quantised_model():
    m = _model(seed=3)
    P = m.cfg.patch
    # quads of the grid only: 17 and 3 * 6^3 - 40 (used here before) have a corner cell past the
    # grid's edge, so their patches were baked from offsets read beyond the table (the kernels
    # now refuse such ids)
    ids = torch.tensor([0, 8, 3 * 6 ** 3 - 50, 250])
    occ, feats = bake_patches(m, ids, P, chunk=3 * P * P)  # chunks of 3 quads
    s, t = texel_coords(P)
    for i, q in enumerate(ids.tolist()):
        cell, frac = texel_points(m, torch.full((P * P,), q), s, t)
        h = m.features(cell, frac)
        alpha = m.alpha_at(cell, frac, h)
        # last-bit differences between the batched and the one-quad evaluation can flip only
        # opacities within a hair of the 0.5 threshold
        clear = (alpha - 0.5).abs() > 1e-3
        assert torch.equal(occ[i].reshape(-1)[clear], (alpha > 0.5)[clear])
        want = m.texture_at(h, quantize=True, pos=cell.float() + frac) * 255
        err = (feats[i].reshape(-1, 8).float() - want).abs().amax(-1)
        assert (err < 1e-3).float().mean() >= 0.95 and err.max() <= 1.0  # at most one 8-bit step


# ------------------------------------------------------------------ visibility
def test_candidate_mask_brute_force():
    n = 5
    g = torch.Generator().manual_seed(0)
    occ = torch.rand(n ** 3, generator=g) < 0.1
    mask = candidate_mask(occ, n)
    ids = torch.arange(3 * n ** 3)
    axis, c = ids // n ** 3, quads.unflatten_index(ids % n ** 3, n)
    u, v = (axis + 1) % 3, (axis + 2) % 3
    valid = (c.gather(1, u[:, None])[:, 0] <= n - 2) & (c.gather(1, v[:, None])[:, 0] <= n - 2)
    corners = quads.quad_corner_cells_reference(ids, n).clamp(0, n ** 3 - 1)  # invalid ids included
    want = valid & occ[corners].any(1)
    assert torch.equal(mask, want)


def test_first_opaque_is_what_the_binary_model_shows():
    m = _model(seed=1, n=8)
    g = torch.Generator().manual_seed(2)
    R = 3000
    o = torch.randn(R, 3, generator=g) * 0.3 + torch.tensor([0.0, 0.0, 3.0])
    target = (torch.rand(R, 3, generator=g) - 0.5) * 1.6
    d = target - o
    d = d / d.norm(dim=-1, keepdim=True)
    first, hit, _ = first_opaque(m, o, d)
    out = m.render(o, d, None, continuous=False, binary=True, supersample=1, quantize=True)
    covered = out["acc_binary"] > 0.5
    assert 0.05 < covered.float().mean() < 0.95  # a mix of opaque and see-through rays
    assert torch.equal(first >= 0, covered)
    assert bool(torch.isin(first[first >= 0], hit).all())


def test_sphere_cameras_look_at_the_centre():
    tmpl = Camera(torch.eye(4), torch.tensor([50.0, 50.0, 20.0, 20.0]), 40, 40)
    centre = torch.tensor([0.5, -0.2, 0.1])
    cams = sphere_cameras(centre, 3.0, tmpl, 64)
    eyes = torch.stack([c.c2w[:3, 3] for c in cams])
    assert torch.allclose((eyes - centre).norm(dim=-1), torch.full((64,), 3.0), atol=1e-5)
    for c in cams:
        fwd = -c.c2w[:3, 2]
        assert torch.allclose(fwd, (centre - c.c2w[:3, 3]) / 3.0, atol=1e-5)
        assert torch.allclose(c.c2w[:3, :3].T @ c.c2w[:3, :3], torch.eye(3), atol=1e-5)
    assert float(eyes[:, 2].max() - centre[2]) > 2.5 and float(eyes[:, 2].min() - centre[2]) < -2.5
    up = look_at(torch.tensor([0.0, 0.0, 5.0]), torch.zeros(3))  # looking straight down z
    assert torch.isfinite(up).all()
