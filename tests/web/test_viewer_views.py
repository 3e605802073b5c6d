"""The viewer opens where the photos were taken (``views.json`` beside the asset): at the first
training camera exactly, with a "views" menu of the capture's cameras and orbit limits that fit
the scene kind -- a forward-facing capture cannot be orbited round to its back, an object can.

Real Chromium through Playwright on a one-quad asset (no training), served by ``hnerf view``'s
server; skipped without Chromium + playwright.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from heritage_nerf.viewer.browser import unavailable

_WHY = unavailable()
pytestmark = pytest.mark.skipif(_WHY is not None, reason=f"browser tests need Chromium + playwright: {_WHY}")


def look_at(eye, target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0)) -> list[float]:
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    z = (eye - target) / np.linalg.norm(eye - target)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, np.cross(z, x), z, eye
    return m.T.reshape(-1).tolist()


def views_json(kind: str, eyes, held_out=()) -> dict:
    views = [{"name": f"p{i}", "label": f"IMG_{i:04d}.JPG", "split": "train", "c2w": look_at(e), "fovY": 50.0,
              "width": 120, "height": 90} for i, e in enumerate(eyes)]
    views += [{"name": f"h{i}", "split": "test", "c2w": look_at(e), "fovY": 50.0, "width": 120, "height": 90}
              for i, e in enumerate(held_out)]
    return {"format": "heritage-nerf-views", "version": 1, "kind": kind, "up": [0, 0, 1], "target": [0, 0, 0],
            "views": views}


def open_viewer(browser, asset_dir, query: str = ""):
    from heritage_nerf.viewer import serve

    ctx = serve(asset_dir, "127.0.0.1", 0)
    s = ctx.__enter__()
    page = browser.new_page(viewport={"width": 160, "height": 120}, device_scale_factor=1)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(s.url + query)
    page.evaluate("window.heritageViewer.ready")
    return page, errors, ctx


def test_opens_at_the_first_photo_with_a_views_menu_and_object_limits(browser, quad_asset):
    asset = quad_asset
    eyes = [(2.0 * math.cos(a), 2.0 * math.sin(a), 1.5) for a in np.linspace(0, 2 * math.pi, 6, endpoint=False)]
    (asset / "views.json").write_text(json.dumps(views_json("object", eyes, held_out=[(0.5, -2.0, 1.0)])))
    page, errors, ctx = open_viewer(browser, asset)
    try:
        cam = page.evaluate("window.heritageViewer.getCamera()")
        first = views_json("object", eyes)["views"][0]
        assert np.allclose(cam["c2w"], first["c2w"], atol=1e-5) and cam["fovY"] == pytest.approx(50.0)
        options = page.locator(".hv-views select option").all_inner_texts()
        assert len(options) == 7 and "IMG_0000.JPG" in options[0] and "held-out" in options[-1]
        page.locator(".hv-views button[aria-label='next view']").click()
        cam = page.evaluate("window.heritageViewer.getCamera()")
        assert np.allclose(cam["c2w"], views_json("object", eyes)["views"][1]["c2w"], atol=1e-5)
        lim = page.evaluate("window.heritageViewer.orbitLimits()")
        assert lim["minAzimuth"] is None or lim["minAzimuth"] < -3  # all round an object: free (JSON: null)
        assert 0 < lim["minPolar"] < lim["maxPolar"] < math.pi  # but not under it
        assert 0 < lim["minDistance"] < 2.0 < lim["maxDistance"]
        page.locator(".hv-views select").select_option("6")  # the held-out photo
        assert page.evaluate("window.heritageViewer.viewer.currentView") == 6
        assert not errors, errors
    finally:
        page.close()
        ctx.__exit__(None, None, None)


def test_a_forward_facing_capture_cannot_be_orbited_to_its_back(browser, quad_asset):
    asset = quad_asset
    eyes = [(x, -3.0, 0.2 + 0.1 * i) for i, x in enumerate((-0.4, -0.2, 0.0, 0.2, 0.4))]
    (asset / "views.json").write_text(json.dumps(views_json("forward", eyes)))
    page, errors, ctx = open_viewer(browser, asset, "?ui=0")  # no menu over the small canvas: drag the scene
    try:
        lim = page.evaluate("window.heritageViewer.orbitLimits()")
        spread = lim["maxAzimuth"] - lim["minAzimuth"]
        assert 0 < spread < math.radians(60)  # the cameras' spread plus a margin, not all round
        assert lim["maxPolar"] - lim["minPolar"] < math.radians(60)
        before = page.evaluate("window.heritageViewer.getCamera()")["c2w"]
        box = page.locator("canvas").bounding_box()
        page.mouse.move(box["x"] + 80, box["y"] + 60)
        page.mouse.down()
        for k in range(1, 21):  # a drag of two widths: far more than the limits allow
            page.mouse.move(box["x"] + 80 + 16 * k, box["y"] + 60)
        page.mouse.up()
        page.wait_for_timeout(300)  # the camera follows the controls on the next frames
        after = page.evaluate("window.heritageViewer.getCamera()")["c2w"]
        assert not np.allclose(before, after)  # it moved ...
        eye = np.asarray(after[12:15])
        target = np.asarray(page.evaluate("window.heritageViewer.viewer.controls.target.toArray()"))
        off = eye - target
        azimuth = math.atan2(off[0], -off[1])  # 0 in front of the quad, where the cameras are
        assert abs(azimuth) < math.radians(35)  # ... but stayed in front, not behind the scene
        assert not errors, errors
    finally:
        page.close()
        ctx.__exit__(None, None, None)


def test_without_views_the_asset_is_framed_as_before(browser, quad_asset):
    asset = quad_asset
    page, errors, ctx = open_viewer(browser, asset)
    try:
        assert page.evaluate("window.heritageViewer.views().length") == 0
        assert page.locator(".hv-views").count() == 0
        lim = page.evaluate("window.heritageViewer.orbitLimits()")
        assert lim["minPolar"] == 0 and lim["maxPolar"] == pytest.approx(math.pi)
        assert not errors, errors
    finally:
        page.close()
        ctx.__exit__(None, None, None)
