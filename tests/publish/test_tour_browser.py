"""Playwright in Chromium: author a three-step tour on the app's viewer page, reload, play it (it
visits the three cameras: the canvas changes, the final camera is the saved one), then play it in
the exported static site served by ``python -m http.server``."""

from __future__ import annotations

import io
import json
import shutil
import sys
import zipfile
from pathlib import Path

import httpx
import numpy as np
import pytest
from publish_helpers import a_tour

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "server"))

from server_helpers import Server, static_site  # noqa: E402

RECORD = """async () => {
  const p = window.hnerfTour || window.heritageViewer.tour;
  const v = window.hnerfApp ? window.hnerfApp.viewer.viewer : window.heritageViewer.viewer;
  p.moveMs = 300; p.dwellMs = 200;
  const seen = [];
  const orig = p.goto.bind(p);
  p.goto = async (i, ms) => { await orig(i, ms); v.renderFrame();
    seen.push({i, cam: v.getCamera(), img: v.renderer.domElement.toDataURL()}); };
  window.__seen = seen;
}"""


def _cameras():
    from heritage_nerf.publish.tours import check_tour

    return [s["camera"] for s in check_tour(a_tour())["steps"]]


def _check_visits(seen, cams):
    assert [s["i"] for s in seen] == [0, 1, 2], [s["i"] for s in seen]
    assert len({s["img"] for s in seen}) == 3, "the canvas must change from step to step"
    for s, c in zip(seen, cams):
        assert np.allclose(s["cam"]["c2w"], c["c2w"], atol=1e-4) and abs(s["cam"]["fovY"] - c["fovY"]) < 1e-4


@pytest.mark.slow
def test_author_reload_play_and_export(browser, small_run, tmp_path):
    from heritage_nerf.server.storage import Store

    data = tmp_path / "data"
    srv = Server(data, workers=0).start()
    try:
        store = Store(data)
        pid = store.create_project({"title": "Lego", "licence": ""})["id"]
        for name, src in (("scene", small_run["scene"]), ("run", small_run["run"]), ("asset", small_run["asset"])):
            shutil.copytree(src, data / "jobs" / "j1" / name)
            store.add_artifact(pid, "j1", name, f"jobs/j1/{name}")
        cams = _cameras()
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(f"{srv.url}/#/projects/{pid}/viewer")
        page.wait_for_selector('.viewer-box[data-ready="1"]', timeout=60000)
        page.click(".tours summary")
        page.fill(".tour-title", "Three views")
        for i, cam in enumerate(cams):
            page.evaluate("c => window.hnerfApp.viewer.viewer.setCamera(c)", cam)
            page.fill(".step-title", f"View {i + 1}")
            page.fill(".step-text", f"**Step** {i + 1}")
            page.click(".step-add")
        page.click(".tour-save")
        page.wait_for_selector(".tour-list li")
        page.reload()
        page.wait_for_selector('.viewer-box[data-ready="1"]', timeout=60000)
        page.wait_for_selector(".tour-list li .tour-play")
        page.evaluate(RECORD)
        page.click(".tour-play")
        page.wait_for_function("() => window.__seen.length === 3 && !window.hnerfTour.playing", timeout=30000)
        _check_visits(page.evaluate("window.__seen"), cams)
        assert "View 3" in page.inner_text(".hv-tour")
        # the project page: publishing needs a licence from the picker; then the links
        page.goto(f"{srv.url}/#/projects/{pid}")
        page.wait_for_selector("select.licence option >> nth=5", state="attached")
        assert page.is_disabled(".publish button.primary")
        page.select_option("select.licence", "http://creativecommons.org/licenses/by-sa/4.0/")
        page.click(".publish >> text=Save licence")
        page.wait_for_selector(".publish button.primary:not([disabled])")
        page.click(".publish button.primary")
        page.wait_for_selector(".publish >> text=metadata")
        assert store.publication(pid)["published"] > 0
        # the paradata, readable
        page.click("text=Paradata: how this model was made")
        page.wait_for_selector(".paradata-inputs tbody tr")
        assert page.locator(".paradata-inputs tbody tr").count() == 135
        text = page.inner_text(".paradata-page")
        assert "135 of 135 images placed" in text and "torch" in text and "step 150" in text
        page.close()
        # the exported static site plays it with no server but a static one
        z = httpx.get(f"{srv.url}/api/projects/{pid}/export", timeout=120)
        assert z.status_code == 200, z.text
        site = tmp_path / "site"
        zipfile.ZipFile(io.BytesIO(z.content)).extractall(site)
        assert json.loads((site / "asset" / "tours.json").read_text())[0]["steps"][2]["title"] == "View 3"
    finally:
        srv.stop()
    with static_site(site) as url:
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(f"{url}/viewer/index.html?ui=0&asset=../asset/")
        page.wait_for_function("() => window.heritageViewer && window.heritageViewer.tour", timeout=30000)
        page.evaluate("() => window.heritageViewer.ready")
        page.wait_for_selector(".hv-tour")
        page.evaluate(RECORD)
        page.click(".hv-tour-play")
        page.wait_for_function("() => window.__seen.length === 3 && !window.heritageViewer.tour.playing", timeout=30000)
        _check_visits(page.evaluate("window.__seen"), cams)
        page.close()
