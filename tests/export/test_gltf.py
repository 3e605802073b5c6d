"""The glTF export: the Khronos validator (npm gltf-validator, tools/gltf-validator) reports no
errors and no warnings; trimesh loads it with the asset's quad counts; the metadata is in
``asset.extras``; the baked colour texture, drawn with the asset's geometry, stays close to the
reference renderer (the view-dependent part is all it loses).

The validator test skips only when Node is absent; it installs the pinned validator
(scripts/gltf_validator_deps.sh, also run by ``make test``) when it is missing.
"""

from __future__ import annotations

import io
import json
import math
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

from heritage_nerf.export import ExportError
from heritage_nerf.export.gltf import glb_bytes, sphere_directions

REPO = Path(__file__).resolve().parents[2]
VALIDATOR = REPO / "tools" / "gltf-validator"
SAMPLE = REPO / "samples" / "lego_100"


@pytest.fixture(scope="module")
def glb(export_asset, metadata, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("glb") / "model.glb"
    path.write_bytes(glb_bytes(export_asset, metadata))
    return path


def _json_chunk(blob: bytes) -> dict:
    magic, version, total = struct.unpack_from("<4sII", blob)
    assert (magic, version, total) == (b"glTF", 2, len(blob))
    n, kind = struct.unpack_from("<I4s", blob, 12)
    assert kind == b"JSON"
    return json.loads(blob[20:20 + n])


@pytest.mark.skipif(shutil.which("node") is None, reason="the glTF validator needs Node (node not on PATH)")
def test_khronos_validator_reports_no_errors(glb, record_property):
    if not (VALIDATOR / "node_modules" / "gltf-validator" / "package.json").is_file():
        r = subprocess.run(["bash", str(REPO / "scripts" / "gltf_validator_deps.sh")],
                           capture_output=True, text=True)
        assert r.returncode == 0, f"installing the glTF validator failed: {r.stderr}"
    r = subprocess.run(["node", str(VALIDATOR / "validate.mjs"), str(glb)], capture_output=True, text=True,
                       timeout=120)
    assert r.stdout, r.stderr
    report = json.loads(r.stdout)
    issues = report["issues"]
    record_property("validator", {k: issues[k] for k in ("numErrors", "numWarnings", "numInfos", "numHints")})
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
    assert r.returncode == 0


def test_trimesh_loads_it_with_the_asset_counts(glb, export_asset, metadata):
    import trimesh

    man = json.loads((export_asset / "manifest.json").read_text())
    scene = trimesh.load(io.BytesIO(glb.read_bytes()), file_type="glb")
    meshes = list(scene.geometry.values())
    kept = sum(p["quads"] for p in man["pages"])
    assert len(meshes) == len(man["pages"])
    assert sum(len(m.faces) for m in meshes) == 2 * kept
    assert sum(len(m.vertices) for m in meshes) == 4 * kept
    for m, p in zip(meshes, man["pages"]):
        image = m.visual.material.baseColorTexture
        assert image.size == (p["width"], p["height"])

    doc = _json_chunk(glb.read_bytes())
    assert doc["asset"]["version"] == "2.0"
    assert doc["asset"]["extras"]["heritage"] == metadata
    rot = np.array(doc["asset"]["extras"]["export"]["world_to_gltf"])[:3, :3]
    assert np.allclose(rot @ [0, 0, 1], [0, 1, 0])  # z-up world -> glTF's y up
    mat = doc["materials"][0]
    assert mat["doubleSided"] and mat["alphaMode"] == "MASK" and "KHR_materials_unlit" in mat["extensions"]


def test_bad_metadata_is_refused(export_asset):
    with pytest.raises(ExportError, match="metadata"):
        glb_bytes(export_asset, ["not", "a", "dict"])


def test_sphere_directions_are_unit_and_balanced():
    d = sphere_directions(32)
    assert torch.allclose(d.norm(dim=-1), torch.ones(32), atol=1e-6)
    assert d.mean(0).abs().max() < 0.05


def test_baked_colours_stay_close_to_the_reference(glb, export_asset, record_property):
    """The glb's texture on the asset's own triangles (same hits, same texels), resolved like the
    viewer, against the reference renderer: only the view dependence is lost."""
    from PIL import Image

    from heritage_nerf.data import load_scene
    from heritage_nerf.models.views import camera_ray_batch, scene_camera
    from heritage_nerf.render import load_asset, render_asset
    from heritage_nerf.render.raster import cast
    from heritage_nerf.render.reference import texel_index

    torch.set_num_threads(1)
    asset = load_asset(export_asset)
    doc, blob = _json_chunk(glb.read_bytes()), glb.read_bytes()
    bin_at = 20 + struct.unpack_from("<I", blob, 12)[0] + 8
    colours = []
    for img in doc["images"]:
        view = doc["bufferViews"][img["bufferView"]]
        png = blob[bin_at + view["byteOffset"]: bin_at + view["byteOffset"] + view["byteLength"]]
        colours.append(torch.from_numpy(np.asarray(Image.open(io.BytesIO(png))).reshape(-1, 4).copy()))
    colour = torch.cat(colours).float() / 255.0  # rows as asset.texels
    scene = load_scene(SAMPLE, "test", 2)
    scores = []
    for i in (0, 5):
        cam = scene_camera(scene, i)
        ref = render_asset(asset, cam, texel_filter="nearest")["rgb"]  # glTF: a NEAREST sampler
        o, d = camera_ray_batch(cam, "cpu", 2)

        def accept(t, b1, b2):
            return asset.texels[texel_index(asset, t, b1, b2), 0] > 0

        tri, _, b1, b2 = cast(asset.triangles, cam.c2w, o, d, (cam.width, cam.height), accept)
        hit = (tri >= 0).nonzero()[:, 0]
        c = asset.background.repeat(o.shape[0], 1)
        c[hit] = colour[texel_index(asset, tri[hit], b1[hit], b2[hit]), :3]
        rgb = c.reshape(-1, 4, 3).mean(1).reshape(ref.shape)
        scores.append(10 * math.log10(1 / float(((rgb - ref) ** 2).mean())))
    record_property("psnr_diffuse_vs_reference", scores)
    assert min(scores) > 25.0, scores


def test_a_scaled_asset_exports_in_metres(glb, export_asset, tmp_path):
    """With manifest.scale set, glTF positions are metres: every coordinate times metres_per_unit."""
    from heritage_nerf.measure.scale import Scale, write_scale

    scaled = tmp_path / "scaled"
    shutil.copytree(export_asset, scaled)
    write_scale(scaled, Scale(0.25, "length", 0.0, "test"))
    doc_m = _json_chunk(glb_bytes(scaled))
    doc_u = _json_chunk(glb.read_bytes())
    assert doc_u["asset"]["extras"]["export"]["units"] == "scene units (unscaled)"
    ex = doc_m["asset"]["extras"]["export"]
    assert ex["units"] == "metres" and ex["scale"]["metres_per_unit"] == 0.25
    m = np.array(ex["world_to_gltf"])[:3, :3]
    assert np.allclose(m @ [0, 0, 1], [0, 0.25, 0])
    for a_m, a_u in zip(doc_m["accessors"][::3], doc_u["accessors"][::3]):  # POSITION accessors
        assert np.allclose(a_m["min"], np.array(a_u["min"]) * 0.25, atol=1e-5)
        assert np.allclose(a_m["max"], np.array(a_u["max"]) * 0.25, atol=1e-5)


def test_the_sky_is_left_out(tmp_path):
    """A glTF viewer frames the model from outside, where the sky's cube would hide it: its pages
    stay out of the glb, and the glb says how many quads it left out."""
    import importlib.util

    from heritage_nerf.render import load_asset

    spec = importlib.util.spec_from_file_location("web_fixtures_gltf", REPO / "tests" / "web" / "conftest.py")
    fx = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fx)
    faces = np.full((6, 3, 3, 4), 200, np.uint8)
    root = fx.make_quad_asset(tmp_path / "sky", 3, sky=(4.0, faces, faces))
    assert len(load_asset(root).manifest["pages"]) == 2
    doc = _json_chunk(glb_bytes(root, {}))
    assert len(doc["meshes"][0]["primitives"]) == 1  # the quad's page only
    assert doc["asset"]["extras"]["export"]["quads"] == 1
    assert doc["asset"]["extras"]["export"]["sky_quads_left_out"] == 6
