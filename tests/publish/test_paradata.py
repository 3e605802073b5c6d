"""Paradata of a real small run: every field present, with true values (hashes recomputed here,
versions read from the installed packages, settings equal to the run's own files)."""

from __future__ import annotations

import hashlib
import json
import os
from importlib import metadata as md

import numpy as np
import torch
from PIL import Image

from heritage_nerf import __version__
from heritage_nerf.export.mobilenerf import up_rotation
from heritage_nerf.publish.paradata import NO_SCALE, build_paradata, describe_image, paradata_for_asset

KEYS = {"inputs", "capture", "software", "training", "evaluation", "scale", "transforms"}


def test_paradata_of_a_real_small_run(small_run):
    p = paradata_for_asset(small_run["asset"])
    assert KEYS <= set(p)
    json.dumps(p, allow_nan=False)  # strict JSON
    # inputs: every image the scene's frames name, each hash recomputed from the file
    frames = set()
    for t in small_run["scene"].glob("transforms*.json"):
        frames |= {f["file_path"].lstrip("./") + ".png" for f in json.loads(t.read_text())["frames"]}
    assert {i["name"] for i in p["inputs"]} == frames and len(frames) == 135
    for rec in p["inputs"][:: 17]:
        blob = (small_run["scene"] / rec["name"]).read_bytes()
        assert rec["sha256"] == hashlib.sha256(blob).hexdigest() and rec["bytes"] == len(blob)
        assert (rec["width"], rec["height"], rec["format"], rec["exif"]) == (100, 100, "PNG", None)
    # capture: posed scene, nothing skipped
    c = p["capture"]
    assert c["total"] == c["registered"] == 135 and c["skipped"] == [] and c["reprojection_error_px"] is None
    assert "given" in c["method"]
    # software: the installed versions
    s = p["software"]
    assert s["heritage-nerf"] == __version__ and s["torch"] == torch.__version__
    assert s["pycolmap"] == md.version("pycolmap") and s["numpy"] == np.__version__
    # training: every setting of config.json, the machine it ran on, its steps and time
    cfg = json.loads((small_run["run"] / "config.json").read_text())
    meta = json.loads((small_run["run"] / "checkpoint" / "meta.json").read_text())
    t = p["training"]
    assert t["config"] == cfg["train"] and t["config"]["steps"] == 150 and t["preset"] == "tiny"
    assert t["machine"]["cpu_count"] == os.cpu_count() and t["machine"]["device"] == "cpu"
    assert t["steps"] == 150 and t["seconds"] == meta["elapsed"] > 0 and t["finished"] is True
    # evaluation: the trainer's held-out PSNR at each stage, last at the final step
    h = p["evaluation"]["training_heldout_psnr"]
    assert h and h[-1]["step"] == 150 and h[-1]["binary"] > 12 and h[-1]["views"] == 3
    # scale: none set; transforms: given poses, then identity, then the glb's up rotation
    assert p["scale"] == NO_SCALE
    tr = p["transforms"]
    assert [x["to"] for x in tr][:2] == ["training world", "asset world"]
    assert np.allclose(tr[0]["matrix"], np.eye(4)) and np.allclose(tr[1]["matrix"], np.eye(4))
    assert np.allclose(np.asarray(tr[2]["matrix"])[:3, :3], up_rotation((0, 0, 1)))


def test_normalisation_scale_and_capture_report_are_recorded(tmp_path, small_run):
    """A capture with SfM (its report and normalisation) and an asset with a scale: recorded as given."""
    scene = tmp_path / "scene"
    (scene / "images").mkdir(parents=True)
    Image.new("RGB", (8, 6), (10, 20, 30)).save(scene / "images" / "a.png")
    rot = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    (scene / "transforms.json").write_text(json.dumps({"frames": [{"file_path": "images/a.png",
                                                                  "transform_matrix": np.eye(4).tolist()}],
        "normalization": {"scale": 0.5, "rotation": rot, "translation": [1.0, 2.0, 3.0], "source_units": "arbitrary"}}))
    (scene / "capture_report.json").write_text(json.dumps({
        "source": "images", "images_in": 12, "images_registered": 10, "mean_reprojection_error": 0.71,
        "points": 3456, "skipped": [{"file": "b.jpg", "reason": "blurred"}], "unregistered": ["c.jpg"]}))
    asset = tmp_path / "asset"
    asset.mkdir()
    man = json.loads((small_run["asset"] / "manifest.json").read_text())
    man["scale"] = {"metres_per_unit": 0.25, "method": "length", "residual": 0.002}
    (asset / "manifest.json").write_text(json.dumps(man))
    p = build_paradata(scene_dir=scene, asset_dir=asset)
    assert p["capture"]["total"] == 12 and p["capture"]["registered"] == 10
    assert p["capture"]["reprojection_error_px"] == 0.71 and p["capture"]["skipped"][0]["reason"] == "blurred"
    assert p["scale"] == {"metres_per_unit": 0.25, "method": "length", "residual": 0.002}
    m = np.asarray(p["transforms"][0]["matrix"])  # x_n = 0.5 * (R x + t)
    x = np.array([1.0, 1.0, 1.0])
    assert np.allclose(m[:3, :3] @ x + m[:3, 3], 0.5 * (np.asarray(rot) @ x + [1, 2, 3]))
    g = np.asarray(p["transforms"][2]["matrix"])[:3, :3]
    assert np.allclose(g, 0.25 * up_rotation((0, 0, 1)))  # the glb in metres
    assert p["inputs"][0]["name"] == "images/a.png" and p["training"]["config"] is None


def test_exif_camera_is_read(tmp_path):
    im = Image.new("RGB", (16, 12), (200, 100, 50))
    exif = Image.Exif()
    exif[271], exif[272] = "Canon", "EOS 5D"
    exif.get_ifd(0x8769)[37386] = 35.0
    im.save(tmp_path / "p.jpg", exif=exif)
    rec = describe_image(tmp_path / "p.jpg", "p.jpg")
    assert rec["exif"]["make"] == "Canon" and rec["exif"]["model"] == "EOS 5D"
    assert rec["exif"]["focal_length_mm"] == 35.0 and (rec["width"], rec["height"]) == (16, 12)


def test_paradata_is_rebuilt_only_when_an_input_changes(tmp_path, monkeypatch):
    """issue 30, item 4: the same inputs answer from the cache; a changed photo, a new
    evaluation or a new checkpoint rebuild it (and only the changed photo is hashed again)."""
    import heritage_nerf.publish.paradata as pd

    photos = []
    for i in range(3):
        p = tmp_path / f"p{i}.png"
        Image.fromarray(np.full((4, 4, 3), 40 * i, np.uint8)).save(p)
        photos.append((p.name, p))
    builds, hashed = [], []
    real_build, real_open = pd._build, open
    monkeypatch.setattr(pd, "_build", lambda *a: builds.append(1) or real_build(*a))
    monkeypatch.setattr(pd, "open", lambda f, *a, **k: hashed.append(str(f)) or real_open(f, *a, **k), raising=False)
    a = build_paradata(inputs=photos)
    b = build_paradata(inputs=photos)
    assert a == b and len(builds) == 1 and len(hashed) == 3
    b["inputs"][0]["name"] = "changed by the caller"  # a copy: the cache is not shared
    assert build_paradata(inputs=photos)["inputs"][0]["name"] == "p0.png" and len(builds) == 1
    build_paradata(inputs=photos, evaluation={"psnr": 20.0})
    assert len(builds) == 2 and len(hashed) == 3  # rebuilt, nothing hashed again
    Image.fromarray(np.full((5, 4, 3), 7, np.uint8)).save(photos[1][1])  # a photo replaced
    c = build_paradata(inputs=photos)
    assert len(builds) == 3 and hashed[3:] == [str(photos[1][1])]
    assert c["inputs"][1]["sha256"] == hashlib.sha256(photos[1][1].read_bytes()).hexdigest() != a["inputs"][1]["sha256"]
