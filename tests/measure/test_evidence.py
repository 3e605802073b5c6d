"""The evidence reader and report maths, by hand and on a real baked asset."""

import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from heritage_nerf.measure.evidence import (
    EvidenceError,
    QuadEvidence,
    error_by_views,
    read_evidence,
    spearman,
    weak_regions,
)


def test_spearman_by_hand():
    assert spearman(np.array([1, 2, 3, 4]), np.array([10, 20, 30, 40])) == pytest.approx(1.0)
    assert spearman(np.array([1, 2, 3, 4]), np.array([4, 3, 2, 1])) == pytest.approx(-1.0)
    # ties: x ranks (0.5, 0.5, 2, 3), y ranks (0, 1, 2, 3) -> Pearson of the ranks
    rx, ry = np.array([0.5, 0.5, 2, 3]) - 1.5, np.array([0, 1, 2, 3]) - 1.5
    assert spearman(np.array([1, 1, 2, 3]), np.array([5, 6, 7, 8])) == pytest.approx(
        (rx * ry).sum() / np.sqrt((rx ** 2).sum() * (ry ** 2).sum()))


def test_error_by_views_bands():
    views = np.array([0, 1, 3, 7, 12, 12])
    err = np.array([0.4, 0.2, 0.3, 0.01, 0.02, 0.0])
    cnt = np.array([2, 2, 3, 1, 1, 0])
    rows = {r["band"]: r for r in error_by_views(views, err, cnt)}
    assert rows["0-1"]["quads"] == 2 and rows["0-1"]["mse"] == pytest.approx(0.6 / 4)
    assert rows["2-4"]["mse"] == pytest.approx(0.1) and rows["2-4"]["psnr"] == pytest.approx(10.0)
    assert rows["10+"]["quads"] == 1  # the quad no held-out pixel showed is not counted


def test_weak_regions_cluster_the_few_seen_quads():
    rng = np.random.default_rng(0)
    a = rng.normal([0, 0, 0], 0.02, (50, 3))  # a weak patch at the origin
    b = rng.normal([1, 1, 0], 0.02, (30, 3))  # another at (1, 1, 0)
    c = rng.normal([0.5, 0.5, 0.5], 0.3, (200, 3))  # well seen everywhere
    views = np.concatenate([np.zeros(50), np.ones(30), np.full(200, 8)]).astype(int)
    ev = QuadEvidence(views, np.ones(280), np.concatenate([a, b, c]))
    regions = weak_regions(ev, np.array([[3.0, 0, 0], [1.0, 3.0, 0]]), max_views=1, min_quads=10)
    assert [r.quads for r in regions] == [50, 30]
    assert np.allclose(regions[0].centre, [0, 0, 0], atol=0.02)
    # each region's camera is its nearer training camera
    assert regions[1].camera["position"] == [1.0, 3.0, 0.0] and regions[0].camera["position"] == [3.0, 0.0, 0.0]
    assert regions[0].views == 0 and regions[1].views == 1


def test_read_evidence_of_a_baked_asset(export_asset, tmp_path):
    import json
    import shutil

    from heritage_nerf.render import load_asset

    asset = load_asset(export_asset)
    ev = read_evidence(asset)
    assert len(ev.views) == asset.triangles.shape[0] // 2 == ev.centres.shape[0]
    assert ev.views.max() > 0
    bare = tmp_path / "bare"
    shutil.copytree(export_asset, bare)
    man = json.loads((bare / "manifest.json").read_text())
    del man["evidence"]
    (bare / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(EvidenceError, match="bake it again"):
        read_evidence(load_asset(bare))


def test_weak_regions_inside_the_object_box_only():
    pts = np.array([[0.0, 0, 0]] * 30 + [[5.0, 5, 5]] * 30)
    ev = QuadEvidence(np.zeros(60, int), np.zeros(60), pts)
    regions = weak_regions(ev, np.array([[2.0, 0, 0]]), min_quads=10, box=([0, 0, 0], 1.0))
    assert [r.quads for r in regions] == [30] and regions[0].centre == [0.0, 0.0, 0.0]


def test_the_sky_is_no_weak_region():
    pts = np.array([[0.0, 0, 0]] * 30 + [[5.0, 5, 5]] * 30)
    sky = np.array([False] * 30 + [True] * 30)
    ev = QuadEvidence(np.zeros(60, int), np.zeros(60), pts, sky)
    regions = weak_regions(ev, np.array([[2.0, 0, 0]]), min_quads=10)
    assert [r.quads for r in regions] == [30] and regions[0].centre == [0.0, 0.0, 0.0]


def test_the_quads_that_count_leave_the_sky_out():
    views = np.array([0, 1, 2, 0, 5])
    ev = QuadEvidence(views, np.zeros(5), np.zeros((5, 3)), np.array([False, False, False, True, False]))
    assert ev.measured().tolist() == [True, True, True, False, True]
    assert ev.weak(1).tolist() == [True, True, False, False, False]  # quad 3 has no view, but is sky
    plain = QuadEvidence(views, np.zeros(5), np.zeros((5, 3)))
    assert plain.measured().all() and plain.weak(1).tolist() == [True, True, False, True, False]


def test_read_evidence_marks_the_skys_pages(export_asset, tmp_path):
    import json
    import shutil

    from heritage_nerf.measure.report import evidence_report
    from heritage_nerf.render import load_asset

    assert read_evidence(load_asset(export_asset)).sky is None
    marked = tmp_path / "marked"
    shutil.copytree(export_asset, marked)
    man = json.loads((marked / "manifest.json").read_text())
    man["pages"][-1]["sky"] = True
    (marked / "manifest.json").write_text(json.dumps(man))
    ev = read_evidence(load_asset(marked))
    q = int(man["pages"][-1]["quads"])
    assert ev.sky.sum() == q and ev.sky[-q:].all()
    report, _ = evidence_report(load_asset(marked), [], max_views=3)
    assert report["quads"] == len(ev.views) - q  # the shares are of the scene's quads only
    assert sum(b["quads"] for b in report["bands"]) == len(ev.views) - q


def test_evidence_report_of_a_baked_asset(export_asset):
    from heritage_nerf.data import load_scene
    from heritage_nerf.measure.report import THUMB_WIDTH, evidence_report
    from heritage_nerf.models.views import scene_camera
    from heritage_nerf.render import load_asset

    asset = load_asset(export_asset)
    scene = load_scene(Path(__file__).resolve().parents[2] / "samples" / "lego_100", "train", 2)
    cams = [scene_camera(scene, i) for i in range(scene.num_images)]
    report, files = evidence_report(asset, cams, max_views=3)
    assert report["quads"] == asset.triangles.shape[0] // 2
    assert sum(b["quads"] for b in report["bands"]) == report["quads"]
    assert report["regions"]  # the tiny run leaves the underside to the extra views: seen by no photo
    for r in report["regions"]:
        assert r["thumbnail"] in files and files[r["thumbnail"]][:8] == b"\x89PNG\r\n\x1a\n"
        assert len(r["camera"]["position"]) == 3 and 0 < r["camera"]["fov_y"] < 180
    for blob in files.values():
        assert Image.open(io.BytesIO(blob)).size[0] == THUMB_WIDTH
