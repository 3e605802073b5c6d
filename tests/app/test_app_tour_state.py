"""Tours that replay what was shown (issue 31, item 3), against a real ``hnerf serve`` and in the
exported static site: on the strip asset (tests/web/strip_asset.py, with its evidence map), a step
added with a section plane (normal +x: x > 0 hidden), the evidence map on and a saved measurement
shown, and a second step with none of them; played after a reload, the first step hides the right
half (white) and tints the left quad red (1 view), its measurement drawn with its label, the second
shows the plain strip -- and the same in the embed and in the exported site served by
``python -m http.server`` (the stored step holds the measurement itself, so it still shows after
the measurement is deleted). A new tour whose step names a measurement deleted since is refused:
the app shows the server's message and nothing is stored."""

from __future__ import annotations

import io
import shutil
import sys
import zipfile
from pathlib import Path

import httpx
import numpy as np
import pytest
from app_helpers import new_page

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "web"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "server"))

from server_helpers import static_site  # noqa: E402
from strip_asset import EYE, FOV, LOW, TOP_F, grey, look_down, make_strip_asset, to_pixel_in  # noqa: E402

from heritage_nerf.server.storage import Store  # noqa: E402

LO, HI = 255 * grey(LOW), 255 * grey(TOP_F)
RED = [255 * (0.4 * grey(LOW) + 0.6), 255 * 0.4 * grey(LOW), 255 * 0.4 * grey(LOW)]  # quad 0: 1 view
# world (x, y, 0) seen from the steps' camera -> drawing-buffer RGB (device pixel ratio 1), read in
# the frame's own task; `which` finds the viewer (the app's or the stand-alone page's)
READ = """([which, pts]) => { const v = which === 'app' ? window.hnerfApp.viewer.viewer : window.heritageViewer.viewer;
  v.renderFrame(); const gl = v.renderer.getContext(), px = new Uint8Array(4);
  const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight, t = Math.tan(Math.PI * FOV / 360) * EYE_Z;
  return pts.map(([x, y]) => { gl.readPixels(Math.round(w / 2 + x / (t * w / h) * w / 2), Math.round(h / 2 + y / t * h / 2),
    1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px); return [px[0], px[1], px[2]]; }); }""".replace("FOV", str(FOV)).replace(
    "EYE_Z", str(EYE[2]))
GOTO = """async ([which, i]) => { const p = which === 'app' ? window.hnerfTour : window.heritageViewer.tour;
  p.stop(); await p.goto(i, 0); return p.notes; }"""


@pytest.fixture
def project(app_server, tmp_path):
    c = app_server.client()
    pid = c.post("/api/projects", json={"title": "Strip tour"}).json()["id"]
    rel = f"projects/{pid}/asset"
    make_strip_asset(tmp_path / "asset", scale={"metres_per_unit": 0.5, "method": "length", "residual": None, "note": "t"})
    shutil.copytree(tmp_path / "asset", app_server.data_dir / rel)
    Store(app_server.data_dir).add_artifact(pid, "job-test", "asset", rel)
    yield pid, c
    c.delete(f"/api/projects/{pid}")  # the server is shared: the projects page test expects none


def check_steps(page, which: str, label: str):
    """Step 1: x > 0 cut away (white), the left quad tinted red, the measurement drawn with its
    label; step 2: the plain strip, no marks."""
    pts = [(-1.0, 0.3), (1.0, 0.0), (0.3, 0.0)]  # quad 0 (1 view), quad 2 (9 views), the raised one
    assert page.evaluate(GOTO, [which, 0]) == []
    got = np.array(page.evaluate(READ, [which, pts]), float)
    assert np.allclose(got, [RED, [255] * 3, [255] * 3], atol=2), got
    assert page.locator(".hv-tour-marks circle").count() == 2
    assert label in page.locator(".hv-tour-readout").inner_text()
    assert page.evaluate(GOTO, [which, 1]) == []
    got = np.array(page.evaluate(READ, [which, pts]), float)
    assert np.allclose(got, [[LO] * 3, [LO] * 3, [HI] * 3], atol=2), got
    assert page.locator(".hv-tour-marks circle").count() == 0 and page.locator(".hv-tour-readout").is_hidden()


def test_a_step_replays_its_section_overlay_and_measurement_in_the_app_and_the_export(browser, app_server, project, tmp_path):
    pid, c = project
    page = new_page(browser, f"{app_server.url}/#/projects/{pid}/viewer")
    page.wait_for_selector(".viewer-box[data-ready='1']", timeout=60_000)
    page.wait_for_selector(".measure-tool .hv-measure")
    page.evaluate("([c, f]) => window.hnerfApp.viewer.viewer.setCamera({c2w: c, fovY: f})", [look_down(EYE), FOV])
    rect = page.locator(".viewer-box canvas").bounding_box()

    def px(x, y):
        return to_pixel_in(rect, x, y)

    # a saved measurement (shown once saved), the section x > 0 cut, the evidence map on
    page.get_by_role("button", name="Measure", exact=True).click()
    page.mouse.click(*px(-1.2, -0.3))
    page.mouse.click(*px(-0.7, 0.3))
    page.get_by_label("Label").fill("plinth")
    page.get_by_role("button", name="Save measurement").click()
    page.wait_for_selector(".measure-item")
    page.get_by_role("button", name="Stop measuring").click()  # off: the clicks below are on panels
    page.locator(".hv-section-mode").select_option("plane")
    page.locator(".hv-section-axis").select_option("x")
    page.locator(".hv-evidence-toggle").check()
    page.wait_for_function("() => window.hnerfApp.viewer.evidence.on")
    page.click(".tours summary")
    page.fill(".tour-title", "Cut and plain")
    page.fill(".step-title", "The cut")
    page.click(".step-add")
    assert "(section, evidence map, measurement)" in page.locator(".step-list").inner_text()
    # the second step shows none of it
    page.locator(".hv-section-mode").select_option("off")
    page.locator(".hv-evidence-toggle").uncheck()
    page.wait_for_function("() => !window.hnerfApp.viewer.evidence.on")
    page.locator(".hv-measure-clear").click()
    page.fill(".step-title", "Plain")
    page.click(".step-add")
    page.click(".tour-save")
    page.wait_for_selector(".tour-list li")
    tour = c.get(f"/api/projects/{pid}/tours").json()[0]
    st = tour["steps"][0]["state"]
    assert st["overlay"] == "evidence" and st["section"]["mode"] == "plane" and st["section"]["normal"] == [1, 0, 0]
    assert st["measurement"]["label"] == "plinth" and st["measurement"]["kind"] == "distance"
    assert tour["steps"][1]["state"] == {"measurement": None, "section": None, "overlay": None}
    # after a reload: Play, then each step's pixels
    page.reload()
    page.wait_for_selector(".viewer-box[data-ready='1']", timeout=60_000)
    page.wait_for_selector(".tour-list li .tour-play")
    page.evaluate("() => { window.hnerfTour.moveMs = 0; window.hnerfTour.dwellMs = 60000; }")
    page.click(".tour-play")
    page.wait_for_function("() => window.hnerfTour.index === 0")
    check_steps(page, "app", "plinth")
    assert page.locator(".hv-evidence-toggle").is_checked() is False  # the switch follows the tour's overlay
    # a new step showing the saved measurement, which is then deleted: "Save tour" shows the
    # server's refusal and nothing is stored
    from playwright.sync_api import expect

    page.get_by_role("button", name="Show measurement plinth").click()
    page.click(".tours summary")
    page.fill(".tour-title", "Stale")
    page.fill(".step-title", "Gone")
    page.click(".step-add")
    assert "(measurement)" in page.locator(".step-list").inner_text()
    mid = st["measurement"]["id"]
    assert c.delete(f"/api/projects/{pid}/measurements/{mid}").status_code == 200
    page.click(".tour-save")
    expect(page.locator(".tours [role=alert]")).to_contain_text(f"this project has no measurement '{mid}'")
    assert len(c.get(f"/api/projects/{pid}/tours").json()) == 1
    assert not page.errors, page.errors  # type: ignore[attr-defined]
    page.close()
    # the embed (the viewer on the project's asset and tours, as other sites frame it)
    page = new_page(browser, f"{app_server.url}/embed/{pid}/?ui=0&embed=1")
    page.evaluate("() => window.heritageViewer.ready")
    page.wait_for_selector(".hv-tour")
    check_steps(page, "site", "plinth")
    assert not page.errors, page.errors  # type: ignore[attr-defined]
    page.close()
    # the API too: a tour naming the deleted measurement is refused, nothing stored
    bad = {k: tour[k] for k in ("title", "lang", "steps")}
    bad["steps"] = [dict(bad["steps"][0], state={**st, "measurement": mid})]
    r = c.post(f"/api/projects/{pid}/tours", json=bad)
    assert r.status_code == 422 and "no measurement" in r.text and len(c.get(f"/api/projects/{pid}/tours").json()) == 1
    # the exported site replays it with only a static server (the measurement is in the step)
    z = httpx.get(f"{app_server.url}/api/projects/{pid}/export", timeout=120)
    assert z.status_code == 200, z.text
    site = tmp_path / "site"
    zipfile.ZipFile(io.BytesIO(z.content)).extractall(site)
    with static_site(site) as url:
        page = new_page(browser, f"{url}/viewer/index.html?ui=0&asset=../asset/")
        page.evaluate("() => window.heritageViewer.ready")
        page.wait_for_selector(".hv-tour")
        check_steps(page, "site", "plinth")
        assert not page.errors, page.errors  # type: ignore[attr-defined]
        page.close()
