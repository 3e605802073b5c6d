"""``hnerf export ASSET --format archive``: a BagIt bag that the bagit library validates, whose glb
passes the Khronos validator, with the parts the issue lists; bad input leaves nothing."""

from __future__ import annotations

import json
import shutil
import subprocess
import zipfile
from pathlib import Path

import bagit
import pytest
from publish_helpers import REPO, a_tour

from heritage_nerf.cli.main import main

VALIDATOR = REPO / "tools" / "gltf-validator"


@pytest.fixture(scope="module")
def bag(small_run, tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("bag")
    (d / "tours.json").write_text(json.dumps([a_tour()]))
    (d / "meta.json").write_text(json.dumps({"title": "Lego", "licence": "CC BY 4.0", "creator": "tests"}))
    rc = main(["export", str(small_run["asset"]), "--format", "archive", "--out", str(d / "bag"),
               "--metadata", str(d / "meta.json"), "--tours", str(d / "tours.json")])
    assert rc == 0
    return d / "bag"


def test_bag_validates_and_holds_every_part(bag, small_run):
    b = bagit.Bag(str(bag))
    b.validate()  # every checksum, the Payload-Oxum, the tag manifest
    assert b.info["Payload-Oxum"] and b.version == "1.0"
    names = set(b.payload_entries())
    for must in ("data/model/model.glb", "data/model/model.obj", "data/model/model.mtl", "data/model/texture0.png",
                 "data/asset/manifest.json", "data/asset/mlp.json", "data/paradata.json", "data/metadata.jsonld",
                 "data/annotations.json", "data/tours.json", "data/measurements.json", "data/README.txt",
                 "data/capture/transforms_train.json", "data/capture/colmap/cameras.txt",
                 "data/capture/colmap/images.txt", "data/photos/train/r_0.png", "data/photos.json"):
        assert must in names, must
    assert json.loads((bag / "data" / "tours.json").read_text())[0]["steps"][0]["title"] == "Step 1"
    assert (bag / "data" / "photos" / "train" / "r_7.png").read_bytes() == \
        (small_run["scene"] / "train" / "r_7.png").read_bytes()
    images = (bag / "data" / "capture" / "colmap" / "images.txt").read_text().split("\n")
    assert sum(1 for line in images if line and not line.startswith("#")) == 135
    obj = (bag / "data" / "model" / "model.obj").read_text()
    assert obj.count("\nf ") > 1000 and "map_Kd texture0.png" in (bag / "data" / "model" / "model.mtl").read_text()


def test_tampering_is_caught(bag, tmp_path):
    copy = tmp_path / "bag"
    shutil.copytree(bag, copy)
    (copy / "data" / "tours.json").write_text("[]\n")
    with pytest.raises(bagit.BagValidationError):
        bagit.Bag(str(copy)).validate()


@pytest.mark.skipif(shutil.which("node") is None, reason="the glTF validator needs Node (node not on PATH)")
def test_archive_glb_passes_the_khronos_validator(bag):
    if not (VALIDATOR / "node_modules" / "gltf-validator" / "package.json").is_file():
        r = subprocess.run(["bash", str(REPO / "scripts" / "gltf_validator_deps.sh")], capture_output=True, text=True)
        assert r.returncode == 0, f"installing the glTF validator failed: {r.stderr}"
    r = subprocess.run(["node", str(VALIDATOR / "validate.mjs"), str(bag / "data" / "model" / "model.glb")],
                       capture_output=True, text=True, timeout=120)
    issues = json.loads(r.stdout)["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]


def test_zip_archive_and_bad_tours(small_run, tmp_path, capsys):
    bad = a_tour()
    del bad["steps"][0]["camera"]
    (tmp_path / "bad.json").write_text(json.dumps([bad]))
    rc = main(["export", str(small_run["asset"]), "--format", "archive", "--out", str(tmp_path / "x"),
               "--tours", str(tmp_path / "bad.json"), "--no-photos"])
    assert rc == 2 and "camera" in capsys.readouterr().err and not (tmp_path / "x").exists()
    assert main(["export", str(small_run["asset"]), "--format", "archive", "--out", str(tmp_path / "a.zip"),
                 "--no-photos"]) == 0
    with zipfile.ZipFile(tmp_path / "a.zip") as z:
        z.extractall(tmp_path / "u")
    b = bagit.Bag(str(tmp_path / "u" / "a"))
    b.validate()
    assert not any(p.startswith("data/photos/") for p in b.payload_entries())
    assert len(json.loads((tmp_path / "u" / "a" / "data" / "photos.json").read_text())["photos"]) == 135


def test_paradata_in_the_glb_and_mobilenerf_exports(small_run, tmp_path):
    from heritage_nerf.publish.archive import read_glb

    assert main(["export", str(small_run["asset"]), "--format", "glb", "--out", str(tmp_path / "m.glb")]) == 0
    doc, _ = read_glb((tmp_path / "m.glb").read_bytes())
    para = doc["asset"]["extras"]["heritage"]["paradata"]
    assert para["training"]["steps"] == 150 and len(para["inputs"]) == 135
    assert main(["export", str(small_run["asset"]), "--format", "mobilenerf", "--out", str(tmp_path / "mn")]) == 0
    assert json.loads((tmp_path / "mn" / "paradata.json").read_text())["software"]["torch"]


def test_colmap_text_of_given_poses_reads_back_in_pycolmap(tmp_path):
    """The COLMAP text model written for a posed scene: pycolmap reads it, and each image's camera
    centre and viewing direction are those of its transforms.json frame."""
    import numpy as np
    import pycolmap

    from heritage_nerf.publish.archive import colmap_text_from_transforms

    scene = REPO / "samples" / "lego_100"
    for name, blob in colmap_text_from_transforms(scene).items():
        (tmp_path / name).write_bytes(blob)
    rec = pycolmap.Reconstruction(str(tmp_path))
    assert rec.num_images() == 135 and rec.num_cameras() == 135
    frames = {f["file_path"].lstrip("./") + ".png": np.asarray(f["transform_matrix"])
              for f in json.loads((scene / "transforms_train.json").read_text())["frames"]}
    cam = next(iter(rec.cameras.values()))
    assert cam.width == 100 and abs(cam.focal_length_x - 50 / np.tan(0.6911112070083618 / 2)) < 1e-3
    checked = 0
    for img in list(rec.images.values())[::20]:
        if img.name not in frames:
            continue
        checked += 1
        c2w = frames[img.name]
        w2c = img.cam_from_world().matrix() if callable(img.cam_from_world) else img.cam_from_world.matrix()
        centre = -w2c[:3, :3].T @ w2c[:3, 3]
        assert np.allclose(centre, c2w[:3, 3], atol=1e-5)
        assert np.allclose(w2c[2, :3], -c2w[:3, 2], atol=1e-5)  # COLMAP +z = OpenGL -z (forward)
    assert checked >= 4


def test_web_export_carries_tours_paradata_jsonld_iiif_and_oembed(small_run):
    from iiif_schema import v4_errors

    from heritage_nerf.publish.export import site_files as web_bundle_files
    from heritage_nerf.publish.metadata import expand_offline

    meta = {"id": "0123456789abcdef", "title": "Lego", "licence": "CC BY 4.0", "creator": "tests"}
    files = web_bundle_files(small_run["asset"], meta, [], tours=[a_tour()], base_url="https://museum.example/lego/")
    assert json.loads(files["asset/tours.json"]) == json.loads(files["tours.json"])
    assert json.loads(files["tours.json"])[0]["steps"][1]["title"] == "Step 2"
    man = json.loads(files["iiif-manifest.json"])
    assert v4_errors(man) == [] and man["id"] == "https://museum.example/lego/iiif-manifest.json"
    assert man["items"][0]["items"][0]["items"][0]["body"]["id"] == "https://museum.example/lego/model.glb"
    assert files["model.glb"][:4] == b"glTF"
    o = json.loads(files["oembed.json"])
    assert o["type"] == "rich" and o["version"] == "1.0" and "viewer/index.html?ui=0&amp;embed=1" in o["html"]
    assert b'type="application/json+oembed" href="oembed.json"' in files["index.html"]
    assert expand_offline(json.loads(files["metadata.jsonld"]), "https://museum.example/lego/")
    assert json.loads(files["paradata.json"])["training"]["steps"] == 150
    from heritage_nerf.export import ExportError

    bad = a_tour()
    del bad["steps"][0]["camera"]
    with pytest.raises(ExportError, match="camera"):
        web_bundle_files(small_run["asset"], meta, [], tours=[bad])
