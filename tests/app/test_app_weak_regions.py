"""Weak regions where people look for them (issue 31, item 1), against a real ``hnerf serve``: the
project page of a capture whose asset (the strip, tests/web/strip_asset.py) has a region seen by
one photo shows that region's thumbnail (the bake's list, grouped once in Python) with the advice
naming the nearest photo; its "Fly to" opens the viewer looking at that region; a list copied from
another asset shows the server's refusal and no thumbnail."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from app_helpers import new_page

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "web"))

from strip_asset import make_strip_asset, write_strip_regions  # noqa: E402

from heritage_nerf.server.storage import Store  # noqa: E402


@pytest.fixture
def project(app_server, tmp_path):
    c = app_server.client()
    pid = c.post("/api/projects", json={"title": "Strip regions"}).json()["id"]
    rel = f"projects/{pid}/asset"
    make_strip_asset(tmp_path / "asset")
    write_strip_regions(tmp_path / "asset")
    shutil.copytree(tmp_path / "asset", app_server.data_dir / rel)
    Store(app_server.data_dir).add_artifact(pid, "job-test", "asset", rel)
    yield pid, c, app_server.data_dir / rel
    c.delete(f"/api/projects/{pid}")  # the server is shared: the projects page test expects none


def test_the_project_page_shows_the_weak_regions_and_flies_to_one(browser, app_server, project):
    from playwright.sync_api import expect

    pid, c, asset = project
    page = new_page(browser, f"{app_server.url}/#/projects/{pid}")
    expect(page.locator(".weak-regions h2")).to_contain_text("Where to take more photos (2)")
    second = page.locator(".weak-region").nth(1)  # quad 0: seen by one photo
    expect(second).to_contain_text("Take more photos from here: near IMG_A.JPG")
    expect(second).to_contain_text("1 quad, 1.0 photos each on average")
    img = second.locator("img")
    expect(img).to_have_attribute("src", f"/api/projects/{pid}/asset/evidence_region_1.png")
    page.wait_for_function("(el) => el.complete && el.naturalWidth === 240", arg=img.element_handle())
    page.get_by_role("link", name="Fly to weak region 2").click()
    page.wait_for_selector(".viewer-box[data-ready='1']", timeout=60_000)
    # the region is in the middle of the view: the picked point there is its centre (-1, 0, 0)
    hit = page.evaluate("() => { const v = window.hnerfApp.viewer; const c = v.viewer.canvas;"
                        " return v.pick(c.clientWidth / 2, c.clientHeight / 2); }")
    assert hit is not None and np.allclose(hit, [-1, 0, 0], atol=0.01), hit
    assert not page.errors, page.errors  # type: ignore[attr-defined]
    # a list of another asset: the server's message, no thumbnail
    doc = json.loads((asset / "weak_regions.json").read_text())
    doc["asset"]["quads"] = 5
    (asset / "weak_regions.json").write_text(json.dumps(doc))
    page.goto(f"{app_server.url}/#/projects/{pid}")
    expect(page.locator(".weak-regions")).to_contain_text("belongs to another asset")
    assert page.locator(".weak-region").count() == 0
    page.close()
