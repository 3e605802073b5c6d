"""The weak-region list beside an asset (measure/weak_list.py, issue 31 item 1), on the hand-made
strip (tests/web/strip_asset.py: quad 0 seen by 1 photo, quad 3 -- raised -- by none): grouped
once in Python with a camera that sees each region, a thumbnail with the weak quads tinted and the
nearest photo named; a list of another asset is refused; the platform's route serves it."""

from __future__ import annotations

import io
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "web"))

from strip_asset import make_strip_asset, write_strip_regions  # noqa: E402

from heritage_nerf.measure.evidence import EvidenceError  # noqa: E402
from heritage_nerf.measure.weak_list import WEAK_REGIONS, asset_key, check_region_list  # noqa: E402


@pytest.fixture(scope="module")
def strip(tmp_path_factory):
    root = make_strip_asset(tmp_path_factory.mktemp("weak") / "asset")
    return root, write_strip_regions(root)


def test_the_list_groups_once_names_the_nearest_photo_and_tints_the_thumbnail(strip):
    from PIL import Image

    root, doc = strip
    man = json.loads((root / "manifest.json").read_text())
    assert doc["asset"] == asset_key(man) and doc["asset"]["quads"] == 4
    assert doc["count"] == 2 and doc["weak_share"] == 0.5  # 2 of the 4 quads have at most 1 view
    raised, left = doc["regions"]  # the least seen first when equal in size
    assert (raised["quads"], raised["views"], left["quads"], left["views"]) == (1, 0.0, 1, 1.0)
    assert np.allclose(raised["centre"], [0.15, 0, 0.5]) and np.allclose(left["centre"], [-1, 0, 0])
    # the nearest photo: IMG_B (1, 0, 3) is 2.64 from the raised quad, IMG_A 2.75; IMG_A over the left one
    assert raised["photo"] == "IMG_B.JPG" and left["photo"] == "IMG_A.JPG"
    assert left["advice"].startswith("Take more photos from here: near IMG_A.JPG")
    assert left["camera"]["position"] == [-1.0, 0.0, 3.0] and left["camera"]["fov_y"] == pytest.approx(60, abs=1e-4)
    # the thumbnail from (-1, 0, 3) looking down at (-1, 0, 0): the weak left quad in the middle,
    # tinted half way to (1, 0.15, 0.1); its 9-view neighbour beyond x = -0.5 is not
    img = np.asarray(Image.open(io.BytesIO((root / left["thumbnail"]).read_bytes())).convert("RGB"), float)
    h, w, _ = img.shape
    g = 255 / (1 + np.exp(-100 / 255))
    assert np.allclose(img[h // 2, w // 2], [0.5 * g + 127.5, 0.5 * g + 0.5 * 0.15 * 255, 0.5 * g + 0.5 * 0.1 * 255], atol=2)
    assert np.allclose(img[h // 2, int(w * 0.95)], [g, g, g], atol=2)


def test_a_list_of_another_asset_is_refused(strip):
    root, doc = strip
    man = json.loads((root / "manifest.json").read_text())
    assert check_region_list(doc, man) is doc
    other = json.loads(json.dumps(doc))
    other["asset"]["quads"] = 5
    with pytest.raises(EvidenceError, match="belongs to another asset"):
        check_region_list(other, man)
    with pytest.raises(EvidenceError, match="not a heritage-nerf-weak-regions file"):
        check_region_list({"regions": []}, man)


def test_the_platform_serves_the_list_and_refuses_another_asset_s(strip, tmp_path):
    from fastapi.testclient import TestClient

    from heritage_nerf.server.app import create_app
    from heritage_nerf.server.config import ServerConfig
    from heritage_nerf.server.storage import Store

    root, doc = strip
    data = tmp_path / "data"
    app = create_app(ServerConfig(data_dir=data))
    with TestClient(app, base_url="http://localhost") as c:
        pid = c.post("/api/projects", json={"title": "Strip"}).json()["id"]
        rel = f"projects/{pid}/asset"
        shutil.copytree(root, data / rel)
        Store(data).add_artifact(pid, "job-test", "asset", rel)
        r = c.get(f"/api/projects/{pid}/weak-regions")
        assert r.status_code == 200, r.text
        got = r.json()
        assert got["count"] == 2 and got["regions"][1]["thumbnail_url"] == f"/api/projects/{pid}/asset/evidence_region_1.png"
        assert c.get(got["regions"][1]["thumbnail_url"]).content[:8] == b"\x89PNG\r\n\x1a\n"
        foreign = {**doc, "asset": {**doc["asset"], "quads": 5}}
        (data / rel / WEAK_REGIONS).write_text(json.dumps(foreign))
        r = c.get(f"/api/projects/{pid}/weak-regions")
        assert r.status_code == 409 and "belongs to another asset" in r.json()["detail"]
        (data / rel / WEAK_REGIONS).unlink()
        r = c.get(f"/api/projects/{pid}/weak-regions")
        assert r.status_code == 404 and "no weak-region list" in r.json()["detail"]
