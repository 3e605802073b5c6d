"""render/asset + render/reference on a hand-made asset: one quad, a 3x3 patch, a one-layer MLP.

The quad lies in the plane z = 0 over [-1, 1]^2 (s along x, t along y) and the camera looks
straight down at it, so every pixel's texel, coverage and colour can be worked out by hand.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from heritage_nerf.bake import atlas
from heritage_nerf.bake import manifest as mf
from heritage_nerf.bake.bundle import write_asset
from heritage_nerf.bake.mesh import mesh_bytes
from heritage_nerf.bake.obj import obj_bytes
from heritage_nerf.bake.textures import rgba_png
from heritage_nerf.models.views import Camera
from heritage_nerf.render import AssetError, load_asset, render_asset

P = 3
BG = [0.0, 0.0, 1.0]


def _features() -> tuple[np.ndarray, np.ndarray]:
    """3x3 patch [row j, column k]: column k = 2 empty; feature 0 = 40 (k + 1) + j, feature 4 = 100."""
    f0 = np.zeros((P, P, 4), np.uint8)
    f1 = np.zeros((P, P, 4), np.uint8)
    for j in range(P):
        for k in range(2):
            f0[j, k, 0] = 40 * (k + 1) + j
            f1[j, k, 0] = 100
    return f0, f1


def _files(version: int = mf.VERSION, width_lie: int = 0, geometry: str = "mesh",
           texel_filter: str = "nearest") -> dict:
    """The one-quad asset's files; ``geometry="obj"`` writes format 1 (an OBJ page)."""
    pg = atlas.plan_pages(1, P, 64)[0]
    corners = np.array([[[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]])
    f0, f1 = _features()
    w = np.zeros((11, 3))
    w[0, 0] = 1.0  # red logit = feature 0
    w[4, 1] = 1.0  # green logit = feature 4
    mlp = {"0_weights": w.tolist(), "0_bias": [0.0, 0.0, -20.0], "obj_num": 1}
    mesh, n_vertices = mesh_bytes(corners)
    names = {**mf.page_files(0), "vertices": n_vertices}
    geo = {"shape0.mesh.bin": mesh}
    if geometry == "obj":
        version = 1
        names = {k: v for k, v in names.items() if k not in ("mesh", "vertices")} | {"obj": "shape0.obj"}
        geo = {"shape0.obj": obj_bytes(corners, atlas.corner_uvs(pg))}
    pages = [{**names, "quads": 1, "width": pg.width + width_lie, "height": pg.height}]
    files = {**geo,
             "shape0.pngfeat0.png": rgba_png(atlas.page_image(pg, f0[None])),
             "shape0.pngfeat1.png": rgba_png(atlas.page_image(pg, f1[None])),
             "mlp.json": json.dumps(mlp).encode()}
    man = mf.build_manifest(pages=pages, grid=1, scene_box=[[-1, -1, -1], [1, 1, 1]], centre=[0, 0, 0],
                            half=1.0, patch=P, mlp={"file": "mlp.json", "layers": [11, 3]}, background=BG,
                            supersample=1, counts={"kept": 1}, source={}, sizes={}, texel_filter=texel_filter)
    man["version"] = version
    files["manifest.json"] = json.dumps(man).encode()
    return files


def _top_camera(n: int) -> Camera:
    """n x n pixels looking down -z from z = 4, the quad filling the image exactly."""
    c2w = torch.eye(4)
    c2w[2, 3] = 4.0  # OpenGL camera axes = world axes: x right, y up, looking along -z
    f = n / 2 * 4.0  # half-width 1 at distance 4
    return Camera(c2w, torch.tensor([f, f, n / 2, n / 2]), n, n)


def test_loads_what_was_written(tmp_path):
    write_asset(tmp_path / "a", _files())
    a = load_asset(tmp_path / "a")
    assert a.triangles.shape == (2, 3, 3) and a.uvs.shape == (2, 3, 2) and a.texels.shape == (9, 8)
    assert a.page_size.tolist() == [[3, 3]] and [w.shape for w, _ in a.layers] == [(11, 3)]
    assert a.background.tolist() == BG and a.supersample == 1


def test_format_1_obj_pages_still_load_the_same(tmp_path):
    """An asset baked before the binary mesh (format 1, an OBJ page) reads as the same triangles,
    UVs and render: the binary mesh moved the bytes, not the geometry."""
    write_asset(tmp_path / "v2", _files())
    write_asset(tmp_path / "v1", _files(geometry="obj"))
    a, b = load_asset(tmp_path / "v2"), load_asset(tmp_path / "v1")
    assert a.manifest["version"] == 2 and b.manifest["version"] == 1
    assert torch.allclose(a.triangles, b.triangles, atol=1e-5) and torch.allclose(a.uvs, b.uvs, atol=1e-6)
    cam = _top_camera(12)
    assert torch.equal(render_asset(a, cam)["rgb"], render_asset(b, cam)["rgb"])


def test_every_pixel_by_hand(tmp_path):
    write_asset(tmp_path / "a", _files())
    a = load_asset(tmp_path / "a")
    n = 12
    out = render_asset(a, _top_camera(n))
    f0, f1 = _features()
    sig = lambda x: 1 / (1 + np.exp(-x))  # noqa: E731
    for row in range(n):
        for col in range(n):
            x = -1 + 2 * (col + 0.5) / n  # world x of the pixel centre
            y = 1 - 2 * (row + 0.5) / n  # image rows go down, world y up
            k, j = round((x + 1) / 2 * (P - 1)), round((y + 1) / 2 * (P - 1))
            if k == 2:
                want, cov = np.array(BG), 0.0
            else:
                want = sig(np.array([f0[j, k, 0] / 255, f1[j, k, 0] / 255, -20.0]))
                cov = 1.0
            assert out["acc"][row, col].item() == cov
            np.testing.assert_allclose(out["rgb"][row, col].numpy(), want, atol=1e-6)
            if cov:
                assert abs(out["depth"][row, col].item() - np.sqrt(16 + x * x + y * y)) < 1e-4


def test_supersampling_averages_features_then_shades(tmp_path):
    write_asset(tmp_path / "a", _files())
    a = load_asset(tmp_path / "a")
    one = render_asset(a, _top_camera(6), supersample=2)
    fine = render_asset(a, _top_camera(12), supersample=1)
    # coverage of a pixel = mean of its 4 sub-samples' coverage (each a pixel of the 12 x 12 image)
    want = fine["acc"].reshape(6, 2, 6, 2).mean((1, 3))
    assert torch.allclose(one["acc"], want)
    # a pixel straddling the empty column blends MLP colour and background by coverage
    partial = (want > 0) & (want < 1)
    assert bool(partial.any())
    r, c = partial.nonzero()[0].tolist()
    cov = want[r, c].item()
    assert abs(one["rgb"][r, c, 2].item() - ((1 - cov) * 1.0 + cov / (1 + np.exp(20)))) < 1e-6
    # a covered pixel whose sub-samples read different texels: the MLP sees the mean feature
    f0, _ = _features()
    k_of = lambda x: round((x + 1) / 2 * (P - 1))  # noqa: E731
    r, c = 2, 1  # pixel (row 2, column 1): sub-sample x in {-0.58, -0.42}, y in {0.08, -0.08}
    xs = [-1 + 2 * (2 * c + i + 0.5) / 12 for i in (0, 1)]
    ys = [1 - 2 * (2 * r + j + 0.5) / 12 for j in (0, 1)]
    mean_f0 = np.mean([f0[k_of(y), k_of(x), 0] for x in xs for y in ys]) / 255
    assert abs(one["rgb"][r, c, 0].item() - 1 / (1 + np.exp(-mean_f0))) < 1e-6


def test_bilinear_filter_by_hand(tmp_path):
    """The manifest's bilinear filter: the four texel centres around the hit, weighted bilinearly
    over the occupied ones (column 2 is empty: its weight goes to columns 0 and 1), kept or
    discarded by the nearest texel."""
    write_asset(tmp_path / "a", _files(texel_filter="bilinear"))
    a = load_asset(tmp_path / "a")
    assert a.texel_filter == "bilinear" and a.manifest["texture"]["filter"] == "bilinear"
    n = 12
    out = render_asset(a, _top_camera(n))
    near = render_asset(a, _top_camera(n), texel_filter="nearest")
    f0, f1 = _features()
    sig = lambda x: 1 / (1 + np.exp(-x))  # noqa: E731
    m = P - 1
    for row in range(n):
        for col in range(n):
            x = -1 + 2 * (col + 0.5) / n
            y = 1 - 2 * (row + 0.5) / n
            lx, ly = (x + 1) / 2 * m, (y + 1) / 2 * m
            if round(lx) == 2:
                assert out["acc"][row, col].item() == 0.0
                continue
            k0, l0 = min(int(np.floor(lx)), m - 1), min(int(np.floor(ly)), m - 1)
            wx, wy = lx - k0, ly - l0
            num, den = np.zeros(2), 0.0
            for k, row_l, w in ((k0, l0, (1 - wx) * (1 - wy)), (k0 + 1, l0, wx * (1 - wy)),
                                (k0, l0 + 1, (1 - wx) * wy), (k0 + 1, l0 + 1, wx * wy)):
                if k < 2:  # occupied
                    num += w * np.array([f0[row_l, k, 0], f1[row_l, k, 0]]) / 255
                    den += w
            want = sig(np.array([*(num / den), -20.0]))
            np.testing.assert_allclose(out["rgb"][row, col].numpy(), want, atol=1e-5)
    assert torch.equal(out["acc"], near["acc"])  # the same fragments are kept
    assert float((out["rgb"] - near["rgb"]).abs().max()) > 0.01


def test_manifest_texel_filter_defaults_to_nearest_and_unknown_ones_are_refused(tmp_path):
    files = _files()
    man = json.loads(files["manifest.json"])
    man["texture"].pop("filter")
    assert mf.texel_filter(mf.check_manifest(man)) == "nearest"
    man["texture"]["filter"] = "trilinear"
    with pytest.raises(AssetError, match="texture filter 'trilinear'"):
        mf.check_manifest(man)


# 4 vertices, one quad whose last corner is vertex 9
_BAD_INDEX = np.zeros(12, "<f4").tobytes() + np.array([0, 1, 2, 9], "<u4").tobytes()


@pytest.mark.parametrize("breakage, message", [
    (lambda f: f.pop("shape0.pngfeat1.png"), "missing"),
    (lambda f: f.update({"manifest.json": json.dumps({"format": "other"}).encode()}), "not a heritage-nerf-asset"),
    (lambda f: f.update({"manifest.json": _files(version=99)["manifest.json"]}), "version 99"),
    (lambda f: f.update({"manifest.json": _files(width_lie=1)["manifest.json"]}), "manifest says"),
    (lambda f: f.update({"shape0.mesh.bin": b"\0" * 5}), "truncated"),
    (lambda f: f.update({"shape0.mesh.bin": _BAD_INDEX}), "out of range"),
    (lambda f: f.update({**_files(geometry="obj"), "shape0.obj": b"v 0 0 0\nvt 0 0\nf 1/1 1/1 1/1 1/1\n"}),
     "triangles"),
    (lambda f: f.update({"mlp.json": b"{}"}), "no layers"),
])
def test_broken_assets_are_refused_with_the_reason(tmp_path, breakage, message):
    files = _files()
    breakage(files)
    write_asset(tmp_path / "a", files)
    with pytest.raises(AssetError, match=message):
        load_asset(tmp_path / "a")


def test_not_an_asset(tmp_path):
    with pytest.raises(AssetError, match="not a baked asset"):
        load_asset(tmp_path)
