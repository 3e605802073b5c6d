"""The MobileNeRF-viewer export: the files parse back (trimesh, Pillow) with the asset's counts;
positions are the asset's under ``world_to_export`` ((x, z, -y) for our z-up world); feature
alphas hold (f + 1) / 2; each viewer's start camera sees the whole object; and the exported
folder rendered with that viewer's maths (export/mobilenerf_check) matches our reference
renderer on the asset at >= 40 dB on interior pixels, while an export without the alpha mapping
does not."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from heritage_nerf.bake.manifest import geometry_file
from heritage_nerf.export import ExportError
from heritage_nerf.export.mobilenerf import (
    VIEWERS,
    default_camera_fits,
    mobilenerf_files,
    obj_vertices,
    up_rotation,
)
from heritage_nerf.export.output import write_tree
from heritage_nerf.render.asset import TRIANGLE_CORNERS, page_quads, parse_obj

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "lego_100"
MIN_PSNR = 40.0
VIEWS = (0, 5)  # test cameras of lego_100 at 50 x 50 px


@pytest.fixture(scope="module")
def exports(export_asset):
    return {v: mobilenerf_files(export_asset, v) for v in VIEWERS}


def _rgba(b: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(b)))


def test_files_parse_back_with_the_asset_counts(export_asset, exports):
    import trimesh

    man = json.loads((export_asset / "manifest.json").read_text())
    files = exports["synthetic"]
    assert set(files) == {"mlp.json", "export.json", "README.md"} | {
        f"shape{i}.{k}" for i in range(len(man["pages"])) for k in ("obj", "pngfeat0.png", "pngfeat1.png")}
    for i, p in enumerate(man["pages"]):
        mesh = trimesh.load(io.BytesIO(files[f"shape{i}.obj"]), file_type="obj", process=False, force="mesh")
        assert len(mesh.faces) == 2 * p["quads"]
        for k in ("feat0", "feat1"):
            im = Image.open(io.BytesIO(files[p[k]]))
            assert im.mode == "RGBA" and im.size == (p["width"], p["height"])
    mlp = json.loads(files["mlp.json"])
    assert mlp["obj_num"] == len(man["pages"])
    assert [len(mlp[f"{i}_bias"]) for i in range(3)] == man["mlp"]["layers"][1:]
    assert "view_synthetic.html" in files["README.md"].decode()


def test_positions_are_the_assets_under_world_to_export(export_asset, exports):
    man = json.loads((export_asset / "manifest.json").read_text())
    p0 = man["pages"][0]
    corners, uvs = page_quads(p0, man["patch"], (export_asset / geometry_file(p0)).read_bytes())
    src = corners.reshape(-1, 3)
    for viewer, files in exports.items():
        m = np.array(json.loads(files["export.json"])["world_to_export"])
        assert m.shape == (4, 4) and np.allclose(m[3], [0, 0, 0, 1])
        s = json.loads(files["export.json"])["scale"]
        assert np.allclose(m[:3, :3] @ m[:3, :3].T, s * s * np.eye(3), atol=1e-9)  # a similarity
        v, vt, faces = parse_obj(files["shape0.obj"])
        want = (corners @ m[:3, :3].T + m[:3, 3])[:, TRIANGLE_CORNERS].reshape(-1, 3, 3)
        assert np.abs(v[faces[..., 0]] - want).max() < 2e-6  # each triangle's corners, in order
        np.testing.assert_allclose(vt[faces[..., 1]], uvs[:, TRIANGLE_CORNERS].reshape(-1, 3, 2), atol=1e-6)
        assert len(obj_vertices(files["shape0.obj"])) == len(v)
        # z-up world: the OBJ's axes are (x, z, -y) as in MobileNeRF's own exports
        assert np.allclose(m[:3, :3] / s, [[1, 0, 0], [0, 0, 1], [0, -1, 0]])
        assert default_camera_fits(m, src, VIEWERS[viewer]), viewer


def test_up_rotation_turns_up_into_plus_y():
    for up in ([0, 0, 1], [0, 1, 0], [1, 0, 0], [0.3, -0.2, 0.9]):
        r = up_rotation(up)
        assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1)
        assert np.allclose(r @ (np.array(up) / np.linalg.norm(up)), [0, 1, 0])
    with pytest.raises(ExportError, match="up"):
        up_rotation([0, 0, 0])


def test_feature_alpha_is_f_plus_one_over_two(export_asset, exports):
    man = json.loads((export_asset / "manifest.json").read_text())
    p = man["pages"][0]
    src0, src1 = (_rgba((export_asset / p[k]).read_bytes()).astype(int) for k in ("feat0", "feat1"))
    out0, out1 = (_rgba(exports["synthetic"][p[k]]).astype(int) for k in ("feat0", "feat1"))
    occ = src0[..., 0] > 0
    for src, out in ((src0, out0), (src1, out1)):
        assert np.array_equal(src[..., :3], out[..., :3])
        err = (2 * out[..., 3] - 255) - src[..., 3]  # what the viewer reads back, in 1/255
        assert set(np.unique(err[occ])) <= {0, 1}
        assert (out[~occ] == 0).all()


def test_unknown_viewer_is_refused(export_asset):
    with pytest.raises(ExportError, match="synthetic"):
        mobilenerf_files(export_asset, "phone")


def _psnr(a, b, mask) -> float:
    mse = float(((a - b)[mask] ** 2).mean())
    return 10 * math.log10(1 / max(mse, 1e-12))


def _scores(export_asset, files, tmp_path) -> list[float]:
    from heritage_nerf.data import load_scene
    from heritage_nerf.export.mobilenerf_check import export_camera, load_export, render_mobilenerf
    from heritage_nerf.models.views import scene_camera
    from heritage_nerf.render import load_asset, render_asset

    torch.set_num_threads(1)
    ex, info = load_export(write_tree(tmp_path / "export", files))
    ref = load_asset(export_asset)
    scene = load_scene(SAMPLE, "test", 2)
    out = []
    for i in VIEWS:
        cam = scene_camera(scene, i)
        a = render_asset(ref, cam, texel_filter="nearest")  # the published viewers read one texel
        b = render_mobilenerf(ex, info, export_camera(cam, info["world_to_export"]))
        interior = (a["acc"] > 0.999) & (b["acc"] > 0.999)
        assert interior.sum() > 200, "the test view shows (almost) no object"
        out.append(_psnr(a["rgb"], b["rgb"], interior))
    return out


@pytest.mark.parametrize("viewer", list(VIEWERS))
def test_mobilenerf_maths_match_the_reference_renderer(export_asset, exports, viewer, tmp_path,
                                                       record_property):
    scores = _scores(export_asset, exports[viewer], tmp_path)
    record_property("psnr_interior", scores)
    assert min(scores) >= MIN_PSNR, scores


def test_without_the_alpha_mapping_the_check_fails(export_asset, exports, tmp_path):
    files = dict(exports["synthetic"])
    for name in files:
        if name.endswith(".png"):
            files[name] = (export_asset / name).read_bytes()  # the native alpha
    assert max(_scores(export_asset, files, tmp_path)) < 35.0


def test_fit_ignores_geometry_outside_the_object_cube():
    from heritage_nerf.export.mobilenerf import fit_similarity, object_points

    man = {"cube": {"centre": [0.0, 0.0, 0.0], "half": 1.0}}
    obj = np.array([[-1.0, -1, -1], [1, 1, 1]])
    far = np.array([[40.0, 0, 0], [0, -60, 0]])  # a contracted scene's background shell
    pts = object_points(np.concatenate([obj, far]), man)
    assert np.array_equal(pts, obj)
    m = fit_similarity(pts, VIEWERS["synthetic"], up_rotation())
    assert np.isclose(np.linalg.norm(m[:3, :3] @ obj[1] + m[:3, 3]), VIEWERS["synthetic"].radius)
    assert np.array_equal(object_points(far, man), far)  # nothing inside: all of them
