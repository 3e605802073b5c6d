"""Measuring on the web app's viewer page, against a real ``hnerf serve`` (no worker): a project
whose baked asset is the hand-made strip (tests/web/strip_asset.py), registered as the project's
artifact. Two clicks -> the readout (the distance of the picked points); saved with a label, it
is listed after a reload and is in the export zip; deleted, it is gone; a click on empty sky says
so and stores nothing; the scale set from two picked points and a typed distance turns the
readouts metric; the section and evidence controls are there."""

from __future__ import annotations

import io
import json
import shutil
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from app_helpers import new_page

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "web"))

from strip_asset import EYE, FOV, look_down, make_strip_asset, to_pixel_in  # noqa: E402

from heritage_nerf.server.storage import Store  # noqa: E402


@pytest.fixture
def project(app_server, tmp_path):
    """A project with the strip as its asset (unscaled, no evidence: the app must say both)."""
    c = app_server.client()
    pid = c.post("/api/projects", json={"title": "Strip"}).json()["id"]
    rel = f"projects/{pid}/asset"
    make_strip_asset(tmp_path / "asset", evidence=False)
    shutil.copytree(tmp_path / "asset", app_server.data_dir / rel)
    Store(app_server.data_dir).add_artifact(pid, "job-test", "asset", rel)
    yield pid, c
    c.delete(f"/api/projects/{pid}")  # the server is shared: the projects page test expects none


def precision4(x: float) -> str:
    """JavaScript's x.toPrecision(4) for 1e-3 <= |x| < 1e4 (trailing zeros kept)."""
    import math

    return f"{x:.{max(0, 3 - math.floor(math.log10(abs(x))))}f}"


def open_viewer(browser, app_server, pid):
    page = new_page(browser, f"{app_server.url}/#/projects/{pid}/viewer")
    page.wait_for_selector(".viewer-box[data-ready='1']", timeout=60_000)
    page.wait_for_selector(".measure-tool .hv-measure")
    page.evaluate("([c, f]) => window.hnerfApp.viewer.viewer.setCamera({c2w: c, fovY: f})", [look_down(EYE), FOV])
    rect = page.locator(".viewer-box canvas").bounding_box()
    return page, (lambda x, y: to_pixel_in(rect, x, y))


def test_measure_save_reload_export_delete_and_sky(browser, app_server, project):
    pid, c = project
    page, px = open_viewer(browser, app_server, pid)
    assert page.locator(".badge.unscaled").is_visible()
    assert page.locator(".hv-evidence-toggle").is_disabled()  # the strip here has no evidence map
    page.get_by_role("button", name="Measure", exact=True).click()
    page.mouse.click(*px(-0.8, -0.3))
    page.mouse.click(*px(0.9, 0.2))
    res = page.evaluate("window.hnerfApp.measure.result")
    d = float(np.linalg.norm(np.subtract(res["points"][1], res["points"][0])))
    assert d == pytest.approx(np.hypot(1.7, 0.5), abs=0.02)  # the points are where we clicked, on z = 0
    assert page.locator(".hv-measure-readout").inner_text() == f"distance: {precision4(d)} units (unscaled)"
    page.get_by_label("Label").fill("crack")
    page.get_by_role("button", name="Save measurement").click()
    page.wait_for_selector(".measure-item")
    saved = c.get(f"/api/projects/{pid}/measurements").json()
    assert len(saved) == 1 and saved[0]["label"] == "crack" and saved[0]["value"] == pytest.approx(d, rel=1e-6)
    assert np.allclose(saved[0]["points"], res["points"], atol=1e-12)
    # empty sky: the message, no point, nothing saved
    page.mouse.click(*px(0.0, 0.95))
    assert "empty sky" in page.locator(".hv-measure-status").inner_text()
    assert page.evaluate("window.hnerfApp.measure.points.length") == 0
    assert page.locator(".measure-save").count() == 0 and len(c.get(f"/api/projects/{pid}/measurements").json()) == 1
    # it survives a reload and is in the export
    page.reload()
    page.wait_for_selector(".measure-item")
    page.get_by_role("button", name="Show measurement crack").click()  # drawn again, its readout back
    assert page.evaluate("window.hnerfApp.measure.result.points") == saved[0]["points"]
    item = page.locator(".measure-item .measure-text").inner_text()
    assert item == f"crack: distance {precision4(d)} units (unscaled)"
    z = zipfile.ZipFile(io.BytesIO(c.get(f"/api/projects/{pid}/export").content))
    exported = json.loads(z.read("measurements.json"))
    assert [m["label"] for m in exported] == ["crack"] and exported[0]["value"] == pytest.approx(d, rel=1e-6)
    # the scale from two points picked on the model, 1.2 m apart: readouts turn metric
    page.evaluate("([c, f]) => window.hnerfApp.viewer.viewer.setCamera({c2w: c, fovY: f})", [look_down(EYE), FOV])
    page.get_by_role("button", name="Pick two points").click()
    page.mouse.click(*px(-1.2, 0.0))
    page.mouse.click(*px(1.2, 0.0))
    page.get_by_label("Distance (m)").fill("1.2")
    page.get_by_role("button", name="Set scale").click()
    page.wait_for_selector(".scale-now")
    s = c.get(f"/api/projects/{pid}/scale").json()
    assert s["method"] == "length" and s["metres_per_unit"] == pytest.approx(0.5, rel=0.01)
    assert "method length" in page.locator(".scale-now").inner_text()
    m = d * s["metres_per_unit"]
    want = f"{m:.3f} m" if m >= 1 else f"{m * 100:.2f} cm"  # residual 0 for one length: no ±
    assert page.locator(".measure-item .measure-text").inner_text() == f"crack: distance {want}"
    # a zero distance is refused with the server's message, nothing changes
    page.get_by_role("button", name="Pick two points").click()
    page.mouse.click(*px(-1.0, 0.0))
    page.mouse.click(*px(1.0, 0.0))
    page.get_by_label("Distance (m)").fill("0")
    page.get_by_role("button", name="Set scale").click()
    page.wait_for_selector(".scale-form [role=alert]")
    assert "positive" in page.locator(".scale-form [role=alert]").inner_text()
    assert c.get(f"/api/projects/{pid}/scale").json()["metres_per_unit"] == pytest.approx(s["metres_per_unit"])
    # delete
    page.get_by_role("button", name="Delete measurement crack").click()
    page.wait_for_selector("text=No measurements saved.")
    assert c.get(f"/api/projects/{pid}/measurements").json() == []
    # the section control cuts the model here too: the cut-away half cannot be picked
    page.locator(".hv-section-mode").select_option("plane")
    page.locator(".hv-section-axis").select_option("x")
    box = page.locator(".viewer-box canvas").bounding_box()
    right, left = px(1.0, 0.0), px(-1.0, 0.0)
    pick = "([x, y]) => window.hnerfApp.viewer.pick(x, y)"
    assert page.evaluate(pick, [right[0] - box["x"], right[1] - box["y"]]) is None
    assert page.evaluate(pick, [left[0] - box["x"], left[1] - box["y"]]) is not None
    assert not page.errors, page.errors
    page.close()
