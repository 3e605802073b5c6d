"""The viewer's inspection tools in real Chromium (software WebGL) on a hand-made asset: three
quads side by side on z = 0 and a fourth above the middle one at z = 0.5.

- measuring: two clicks -> the readout, checked against the distance of the picked points, and
  the picked points against a Python replica of the pick maths (docs/viewer.md, "Picking");
  a click on empty sky says so and adds nothing;
- the section plane hides what is in front (pixels), and a cut-away part cannot be picked;
- surface shading follows the light;
- the evidence overlay tints each quad as its evidence texel says (pixels), the hover readout;
  without an evidence map the control is disabled with the reason;
- the orthographic top view and its scale bar.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from strip_asset import EYE, FOV, LOW, TOP_F, H, W, grey, look_down, make_strip_asset, to_pixel, write_strip_regions

from heritage_nerf.viewer.browser import unavailable

_WHY = unavailable()
pytestmark = pytest.mark.skipif(_WHY is not None, reason=f"browser tests need Chromium + playwright: {_WHY}")


def replica_pick(px: int, py: int, z: float = 0.0) -> np.ndarray:
    """docs/viewer.md's pick maths in Python: CSS pixel -> G-buffer sub-sample -> its centre's
    ray -> the surface (here the plane at height z)."""
    gw, gh = 2 * W, 2 * H  # devicePixelRatio 1, resolution scale 1, supersample 2
    gx, gy = min(gw - 1, math.floor(px / W * gw)), min(gh - 1, math.floor((1 - py / H) * gh))
    nx, ny = 2 * (gx + 0.5) / gw - 1, 2 * (gy + 0.5) / gh - 1
    t = math.tan(math.radians(FOV / 2))
    d = np.array([nx * t * gw / gh, ny * t, -1.0])  # camera axes = world axes for look_down
    eye = np.array(EYE)
    return eye + d * (z - eye[2]) / d[2]


READ = """(pts) => { const v = heritageViewer.viewer; v.renderFrame(); const gl = v.renderer.getContext();
  const h = gl.drawingBufferHeight, px = new Uint8Array(4);
  return pts.map(([x, y]) => {
    gl.readPixels(x, h - 1 - y, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
    return [px[0], px[1], px[2]];
  }); }"""


def pixels(page, pts) -> np.ndarray:
    """RGB of the drawing buffer at CSS pixels ``pts`` (read in the frame's own task)."""
    return np.array(page.evaluate(READ, [list(p) for p in pts]), float)


@pytest.fixture(scope="module")
def strip(tmp_path_factory):
    root = make_strip_asset(tmp_path_factory.mktemp("strip") / "asset",
                            scale={"metres_per_unit": 0.5, "method": "length", "residual": 0.01, "note": "test"})
    write_strip_regions(root)
    return root


def _open(browser, url: str):
    """``(page, errors)``: the viewer at ``url``, looking down on the strip, tools shown."""
    page = browser.new_page(viewport={"width": W, "height": H}, device_scale_factor=1)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.evaluate("window.heritageViewer.ready")
    page.evaluate("([c, f]) => heritageViewer.setCamera({c2w: c, fovY: f})", [look_down(EYE), FOV])
    page.get_by_role("button", name="Inspect").click()
    return page, errors


@pytest.fixture
def viewer_page(browser, strip):
    from heritage_nerf.viewer import serve

    with serve(strip, "127.0.0.1", 0) as s:
        page, errors = _open(browser, s.url)
        yield page
        assert not errors, errors
        page.close()


def test_two_clicks_give_the_distance_of_the_picked_points(viewer_page, strip):
    page = viewer_page
    page.get_by_role("button", name="Measure", exact=True).click()
    a, b = to_pixel(-0.8, -0.3), to_pixel(0.9, 0.2)
    page.mouse.click(*a)
    page.mouse.click(*b)
    res = page.evaluate("heritageViewer.measure.result")
    pa, pb = np.array(res["points"][0]), np.array(res["points"][1])
    # the picked points are the replica's, on the ground quads (z = 0; b is beside the raised quad)
    assert np.allclose(pa, replica_pick(*a), atol=2e-4) and np.allclose(pb, replica_pick(*b), atol=2e-4)
    d = float(np.linalg.norm(pb - pa))
    assert res["kind"] == "distance" and res["value"] == pytest.approx(d, rel=1e-6)
    m = d * 0.5  # metres (scale 0.5 m per unit, residual 1 %)
    want = f"{m * 100:.2f} cm ± {m * 100 * 0.01:.2f} cm" if m < 1 else f"{m:.3f} m ± {m * 0.01:.3f} m"
    assert page.locator(".hv-measure-readout").inner_text() == f"distance: {want}"
    # a click on the white background beyond the strip: the message, no point
    page.mouse.click(*to_pixel(0.0, 0.9))
    assert "empty sky" in page.locator(".hv-measure-status").inner_text()
    assert page.evaluate("heritageViewer.measure.points.length") == 0
    assert page.evaluate("([x, y]) => heritageViewer.pick(x, y)", list(to_pixel(0.0, 0.9))) is None
    # the raised quad is picked at its own height: the first opaque surface
    top = page.evaluate("([x, y]) => heritageViewer.pick(x, y)", list(to_pixel(0.0, 0.0)))
    assert top["point"][2] == pytest.approx(0.5, abs=1e-4)
    # heritage_nerf.viewer.pick (the Python replica, ray-cast on the asset) picks the same points
    from heritage_nerf.render import load_asset
    from heritage_nerf.viewer.pick import pick_point

    asset = load_asset(strip)
    cam = page.evaluate("heritageViewer.getCamera()")
    for q in (a, b, to_pixel(0.0, 0.0), to_pixel(0.35, -0.45), (451.5, 300.25), to_pixel(0.0, 0.9)):
        web = page.evaluate("([x, y]) => heritageViewer.pick(x, y)", list(q))
        py = pick_point(asset, cam["c2w"], cam["fovY"], (W, H), *q)
        assert (web is None) == (py is None), q
        if py is not None:
            assert np.allclose(web["point"], py, atol=1e-4), (q, web, py)  # 1e-4: 3 % of a sub-sample
    # angle and height kinds through the panel
    page.locator(".hv-measure-kind").select_option("angle")
    for x, y in ((1.0, 0.0), (-1.0, 0.0), (-1.0, 0.3)):
        page.mouse.click(*to_pixel(x, y))
    assert page.evaluate("heritageViewer.measure.result.value") == pytest.approx(90.0, abs=0.2)
    page.locator(".hv-measure-kind").select_option("height")
    page.mouse.click(*to_pixel(-1.0, 0.0))  # ground point, up +z
    page.mouse.click(*to_pixel(0.0, 0.0))  # the raised quad
    r = page.evaluate("heritageViewer.measure.result")
    assert r["value"] == pytest.approx(0.5, abs=1e-4) and r["plane"]["normal"] == [0, 0, 1]
    page.locator(".hv-measure-ground").select_option("three")  # the plane through three ground points
    for x, y in ((-0.9, -0.3), (0.8, -0.3), (-0.9, 0.3), (0.1, 0.0)):  # (clear of the panels on the left)
        page.mouse.click(*to_pixel(x, y))
    r = page.evaluate("heritageViewer.measure.result")
    assert r["value"] == pytest.approx(0.5, abs=1e-4) and r["plane"]["normal"][2] == pytest.approx(1, abs=1e-4)
    page.locator(".hv-measure-kind").select_option("polyline")
    pts = [(-0.9, -0.3), (-0.9, 0.3), (0.9, 0.3)]
    for x, y in pts:
        page.mouse.click(*to_pixel(x, y))
    picked = np.array(page.evaluate("heritageViewer.measure.points"))
    page.get_by_role("button", name="Finish line").click()
    r = page.evaluate("heritageViewer.measure.result")
    assert r["kind"] == "polyline" and len(r["points"]) == 3
    assert r["value"] == pytest.approx(np.linalg.norm(np.diff(picked, axis=0), axis=1).sum(), rel=1e-6)
    assert r["value"] == pytest.approx(0.6 + 1.8, abs=0.01)


def test_section_plane_hides_what_is_in_front_and_cannot_be_picked(viewer_page):
    page = viewer_page
    mid, left, right = to_pixel(0.0, 0.0), to_pixel(-1.0, 0.0), to_pixel(1.0, 0.0)
    lo, hi = 255 * grey(LOW), 255 * grey(TOP_F)
    before = pixels(page, [mid, left, right])
    assert np.allclose(before, [[hi] * 3, [lo] * 3, [lo] * 3], atol=2)
    # a plane at z = 0.25, normal +z (towards the camera): the raised quad in front is hidden
    page.evaluate("heritageViewer.setSection({mode: 'plane', normal: [0, 0, 1], offset: 0.25, thickness: 0})")
    assert np.allclose(pixels(page, [mid, left]), [[lo] * 3, [lo] * 3], atol=2)
    assert page.evaluate("([x, y]) => heritageViewer.pick(x, y).point[2]", list(mid)) == pytest.approx(0, abs=1e-4)
    # the panel: normal x at offset 0 hides x > 0 (background white there), and it cannot be picked
    page.locator(".hv-section-mode").select_option("plane")
    page.locator(".hv-section-axis").select_option("x")
    px = pixels(page, [left, right])
    assert np.allclose(px, [[lo] * 3, [255] * 3], atol=2)
    assert page.evaluate("([x, y]) => heritageViewer.pick(x, y)", list(right)) is None
    # a thin slab: -1.4 <= x <= -0.6 is kept, the rest on either side is hidden
    page.evaluate("heritageViewer.setSection({mode: 'slab', normal: [1, 0, 0], offset: -0.6, thickness: 0.8})")
    px = pixels(page, [left, to_pixel(-1.45, 0.0), right])
    assert np.allclose(px, [[lo] * 3, [255] * 3, [255] * 3], atol=2)
    page.evaluate("heritageViewer.setSection({mode: 'off', normal: [0, 0, 1], offset: 0, thickness: 0})")
    assert np.allclose(pixels(page, [mid]), [[hi] * 3], atol=2)


def test_surface_shading_follows_the_light_and_the_top_view_has_a_scale_bar(viewer_page):
    page = viewer_page
    page.locator(".hv-surface").check()
    page.evaluate("heritageViewer.setLight(0, 90)")  # straight above: n.L = 1
    assert np.allclose(pixels(page, [to_pixel(-1.0, 0.1)]), [[255] * 3], atol=2)
    page.evaluate("heritageViewer.setLight(0, 30)")  # 30 degrees up: 0.12 + 0.88 sin 30
    assert np.allclose(pixels(page, [to_pixel(-1.0, 0.1)]), [[255 * (0.12 + 0.88 * 0.5)] * 3], atol=3)
    page.locator(".hv-surface").uncheck()
    page.locator(".hv-ortho-top").click()
    assert page.evaluate("() => heritageViewer.viewer.viewCamera.isOrthographicCamera") is True
    page.evaluate("heritageViewer.renderFrame()")
    label = page.locator(".hv-scalebar span").inner_text()
    width = page.evaluate("document.querySelector('.hv-scalebar-bar').getBoundingClientRect().width")
    # orthographic: H px span the 2.2 radii of the view at every depth (radius |(3, 1, 0.5)| / 2)
    ppu = H / (2 * 1.1 * math.sqrt(3 ** 2 + 1 + 0.5 ** 2) / 2)
    value, unit = label.split()
    metres = float(value) * {"mm": 1e-3, "cm": 1e-2, "m": 1.0}[unit]
    assert width == pytest.approx(metres / 0.5 * ppu, rel=0.02) and 60 < width < 200


def test_evidence_overlay_draws_the_colours_of_its_texels(viewer_page):
    page = viewer_page
    pts = [to_pixel(-1.0, 0.3), to_pixel(-0.3, 0.2), to_pixel(1.0, 0.0), to_pixel(0.0, 0.0)]  # q0, q1 beside q3, q2, q3
    lo, hi = grey(LOW), grey(TOP_F)
    page.locator(".hv-evidence-toggle").check()
    # predicates as functions: an expression string is eval-ed, which the viewer's CSP forbids
    page.wait_for_function("() => heritageViewer.evidence.on")
    red = lambda g: [255 * (0.4 * g + 0.6), 255 * 0.4 * g, 255 * 0.4 * g]  # noqa: E731
    yellow = lambda g: [255 * (0.4 * g + 0.6), 255 * (0.4 * g + 0.6), 255 * 0.4 * g]  # noqa: E731
    want = [red(lo), yellow(lo), [255 * lo] * 3, red(hi)]  # views 1, 3, 9, 0
    assert np.allclose(pixels(page, pts), want, atol=2), pixels(page, pts)
    # hover: the texel's views and px/cm (px/unit 100 at 0.5 m per unit: 200 px/m = 2 px/cm)
    page.mouse.move(*pts[1])
    page.wait_for_function("() => document.querySelector('.hv-evidence-readout').textContent.includes('views')")
    assert page.locator(".hv-evidence-readout").inner_text() == "3 views · 2.00 px/cm"
    page.locator(".hv-evidence-toggle").uncheck()
    page.wait_for_function("() => !heritageViewer.evidence.on")
    assert np.allclose(pixels(page, pts[:1]), [[255 * lo] * 3], atol=2)
    # the weakly seen regions, as the bake's list has them (Python grouped them: write_strip_regions):
    # the raised quad (0 views) and the left one (1 view), each with a camera that sees it
    page.get_by_role("button", name="Weakly seen regions").click()
    page.wait_for_selector(".hv-weak-list li >> nth=1")
    regions = page.evaluate("heritageViewer.evidence.weakRegions()")
    assert [(r["quads"], r["views"]) for r in regions] == [(1, 0), (1, 1)]
    assert np.allclose(regions[0]["centre"], [0.15, 0, 0.5], atol=1e-6)
    assert np.allclose(regions[1]["centre"], [-1, 0, 0], atol=1e-6)
    assert "near IMG_A.JPG" in page.locator(".hv-weak-list li >> nth=1").inner_text()
    page.get_by_role("button", name="Fly to weak region 2").click()
    hit = page.evaluate(f"heritageViewer.pick({W / 2}, {H / 2})")
    assert np.allclose(hit["point"], [-1, 0, 0], atol=0.01)  # it is in the middle of the view


def test_a_region_list_of_another_asset_is_refused(browser, strip, tmp_path):
    """A weak_regions.json copied from another bake: a message, no region listed."""
    import shutil

    from heritage_nerf.viewer import serve

    from playwright.sync_api import expect

    asset = tmp_path / "asset"
    shutil.copytree(strip, asset)
    doc = json.loads((asset / "weak_regions.json").read_text())
    doc["asset"]["bytes"]["shape0.mesh.bin"] += 24  # another bake: one more quad's worth of mesh
    (asset / "weak_regions.json").write_text(json.dumps(doc))
    with serve(asset, "127.0.0.1", 0) as s:
        page, errors = _open(browser, s.url)
        page.get_by_role("button", name="Weakly seen regions").click()
        expect(page.locator(".hv-evidence-readout")).to_contain_text("belongs to another asset")
        assert page.locator(".hv-weak-list li").count() == 0
        assert not errors, errors
        page.close()


def test_without_an_evidence_map_the_control_says_why(browser, tmp_path):
    from heritage_nerf.viewer import serve

    asset = make_strip_asset(tmp_path / "plain", evidence=False)
    with serve(asset, "127.0.0.1", 0) as s:
        page = browser.new_page(viewport={"width": W, "height": H}, device_scale_factor=1)
        page.goto(s.url)
        page.evaluate("window.heritageViewer.ready")
        page.get_by_role("button", name="Inspect").click()
        box = page.locator(".hv-evidence-toggle")
        assert box.is_disabled()
        assert "re-bake" in page.locator(".hv-evidence label").get_attribute("title")
        # unscaled: the readout says so
        page.evaluate("([c, f]) => heritageViewer.setCamera({c2w: c, fovY: f})", [look_down(EYE), FOV])
        page.get_by_role("button", name="Measure", exact=True).click()
        page.mouse.click(*to_pixel(-1.0, 0.0))
        page.mouse.click(*to_pixel(1.0, 0.0))
        assert page.locator(".hv-measure-readout").inner_text().endswith("units (unscaled)")
        page.close()


def test_hnerf_view_saves_a_measurement_that_a_reload_shows(browser, strip, tmp_path):
    """issue 31, item 4: the stand-alone viewer saves to the asset's measurements.json."""
    import json
    import shutil

    from playwright.sync_api import expect

    from heritage_nerf.viewer import serve

    asset = tmp_path / "asset"
    shutil.copytree(strip, asset)
    with serve(asset, "127.0.0.1", 0) as s:
        page, errors = _open(browser, s.url)
        assert "none saved yet" in page.locator(".hv-saved-list").inner_text()
        page.get_by_role("button", name="Measure", exact=True).click()
        page.mouse.click(*to_pixel(-0.8, -0.3))
        page.mouse.click(*to_pixel(0.9, 0.2))
        res = page.evaluate("heritageViewer.measure.result")
        page.get_by_label("label of the measurement").fill("plinth width")
        page.get_by_role("button", name="Save measurement").click()
        expect(page.locator(".hv-saved-status")).to_contain_text("saved to measurements.json")
        stored = json.loads((asset / "measurements.json").read_text())
        assert len(stored) == 1 and stored[0]["label"] == "plinth width" and stored[0]["kind"] == "distance"
        assert stored[0]["points"] == res["points"] and stored[0]["value"] == pytest.approx(res["value"], rel=1e-9)
        page.reload()
        page.evaluate("window.heritageViewer.ready")
        page.get_by_role("button", name="Inspect").click()
        listed = page.locator(".hv-saved-list").inner_text()
        assert "plinth width" in listed and stored[0]["text"] in listed
        page.get_by_role("button", name="delete plinth width").click()
        expect(page.locator(".hv-saved-list")).to_contain_text("none saved yet")
        assert json.loads((asset / "measurements.json").read_text()) == []
        assert not errors, errors
        page.close()
