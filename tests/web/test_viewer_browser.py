"""The viewer in a real browser (Python Playwright driving Debian's Chromium, software WebGL)
against the reference renderer: a small trained run is baked and served with ``hnerf view``'s
server; the canvas at three test cameras must match ``render_asset`` (PSNR >= 30 dB); a saved
camera path plays (frames change, and each frame is the Python path's camera); the TypeScript and
Python path maths agree; a missing or malformed asset gives a readable page.

Skipped when /usr/bin/chromium or playwright is missing (scripts/ci_browser_deps.sh installs them).
The run (tiny preset, 200 steps at 50 x 50 px) and its asset take about 1.5 minutes on 2 cores.
"""

from __future__ import annotations

import io
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

from heritage_nerf.viewer.browser import unavailable

_WHY = unavailable()
pytestmark = pytest.mark.skipif(_WHY is not None, reason=f"browser tests need Chromium + playwright: {_WHY}")

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "samples" / "lego_100"
SIZE = 100  # canvas and reference image size (the sample's full resolution)
VIEWS = (0, 3, 7)  # test-split cameras
MIN_PSNR = 30.0


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(((a.astype(np.float64) - b.astype(np.float64)) ** 2).mean()) / 255.0 ** 2
    return 10 * math.log10(1 / max(mse, 1e-12))


@pytest.fixture(scope="session")
def lego_asset(tmp_path_factory) -> Path:
    import torch

    from heritage_nerf.bake import bake_run
    from heritage_nerf.training import train

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        root = tmp_path_factory.mktemp("viewer")
        train(SAMPLE, root / "run", preset="tiny", steps=200, downscale=2, device="cpu", sink=None,
              overrides={"max_rays": 1024, "hits_per_step": 8192})
        bake_run(root / "run", root / "asset", extra_views=32, device="cpu")
    finally:
        torch.set_num_threads(before)
    man = json.loads((root / "asset" / "manifest.json").read_text())
    assert man["counts"]["kept"] > 100, "the tiny run baked (almost) no quads"
    return root / "asset"


@pytest.fixture(scope="session")
def reference(lego_asset):
    import torch

    from heritage_nerf.render import load_asset

    torch.set_num_threads(1)
    return load_asset(lego_asset)


@pytest.fixture(scope="session")
def server(lego_asset):
    from heritage_nerf.viewer import serve

    with serve(lego_asset, "127.0.0.1", 0) as s:
        yield s


def open_page(browser, url: str, size: int = SIZE, wait: bool = True):
    page = browser.new_page(viewport={"width": size, "height": size}, device_scale_factor=1)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    if wait:
        page.evaluate("window.heritageViewer.ready")
        assert page.evaluate("window.devicePixelRatio") == 1
    page.errors = errors  # type: ignore[attr-defined]
    return page


@pytest.fixture
def page(browser, server):
    p = open_page(browser, server.url + "?ui=0")
    yield p
    assert not p.errors, p.errors
    p.close()


def canvas_rgb(page) -> np.ndarray:
    from PIL import Image

    png = page.locator("canvas").screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def scene_camera(i: int):
    """Test camera ``i`` of the sample at SIZE x SIZE: (Camera, c2w column-major, fovY degrees)."""
    import torch

    from heritage_nerf.data import load_scene
    from heritage_nerf.models.views import Camera

    scene = load_scene(SAMPLE, "test", 1)
    fy = float(scene.intrinsics[i][1]) * SIZE / scene.height
    fov = math.degrees(2 * math.atan(SIZE / (2 * fy)))
    c2w = scene.c2w[i].double()
    cam = Camera(c2w.float(), torch.tensor([fy, fy, SIZE / 2, SIZE / 2]), SIZE, SIZE)
    return cam, c2w.T.reshape(-1).tolist(), fov


def show(page, c2w: list[float], fov: float) -> np.ndarray:
    page.evaluate("([c, f]) => { heritageViewer.setCamera({c2w: c, fovY: f}); heritageViewer.renderFrame(); }",
                  [c2w, fov])
    return canvas_rgb(page)


def ref_rgb(asset, cam) -> np.ndarray:
    from heritage_nerf.files import to_uint8
    from heritage_nerf.render import render_asset

    return to_uint8(render_asset(asset, cam)["rgb"].clamp(0, 1))


def test_views_match_the_reference_renderer(page, reference, record_property):
    scores = {}
    for i in VIEWS:
        cam, c2w, fov = scene_camera(i)
        got = show(page, c2w, fov)
        assert got.shape == (SIZE, SIZE, 3)
        scores[i] = psnr(got, ref_rgb(reference, cam))
    record_property("psnr", scores)
    print("browser vs reference PSNR (dB):", {k: round(v, 2) for k, v in scores.items()})
    assert min(scores.values()) >= MIN_PSNR, scores


def test_depth_output_matches_the_reference_depth(page, reference):
    from heritage_nerf.render import render_asset

    cam, c2w, fov = scene_camera(VIEWS[0])
    page.evaluate("heritageViewer.setOutput('depth')")
    got = show(page, c2w, fov)
    near, far = page.evaluate("heritageViewer.depthRange()")
    r = render_asset(reference, cam)
    z = np.clip((r["depth"].numpy() - near) / (far - near), 0, 1)
    want = np.round(255 * r["acc"].numpy() * (1 - z))
    assert np.array_equal(got[..., 0], got[..., 1])
    assert psnr(got[..., 0], want) >= MIN_PSNR
    page.evaluate("heritageViewer.setOutput('rgb')")


def test_stats_count_the_triangles_and_draw_calls(page, lego_asset):
    man = json.loads((lego_asset / "manifest.json").read_text())
    cam, c2w, fov = scene_camera(VIEWS[1])
    show(page, c2w, fov)
    s = page.evaluate("heritageViewer.stats()")
    assert s["triangles"] == man["counts"]["triangles"] == 2 * sum(p["quads"] for p in man["pages"])
    assert s["drawCalls"] == len(man["pages"]) + 1
    assert (s["width"], s["height"]) == (SIZE, SIZE)
    time.sleep(0.5)
    assert page.evaluate("heritageViewer.stats().fps") > 0


def _test_path():
    from heritage_nerf.render import camera_path as cp

    # uneven times, a quaternion given with the opposite sign, a changing fov
    kfs = [cp.keyframe_from_c2w(t, cp.look_at(eye, [0, 0, 0.2], [0, 0, 1]), fov)
           for t, eye, fov in ((0.0, [3.5, -1.0, 2.0], 40.0), (0.4, [2.0, 3.0, 1.5], 45.0),
                               (1.5, [-3.0, 1.0, 2.5], 35.0), (2.0, [-1.0, -3.5, 1.0], 40.0))]
    kfs[2].quaternion = -kfs[2].quaternion
    return cp.CameraPath(kfs, fps=8.0, duration=2.0, width=SIZE, height=SIZE)


def test_typescript_and_python_paths_agree(page):
    path = _test_path()
    times = [float(t) for t in np.linspace(-0.1, 2.1, 45)] + [0.4, 1.5]
    got = page.evaluate("([p, t]) => heritageViewer.samplePath(p, t)", [path.to_json(), times])
    for t, g in zip(times, got):
        pos, q, fov = path.sample(t)
        np.testing.assert_allclose(g["position"], pos, atol=1e-9, err_msg=f"t={t}")
        np.testing.assert_allclose(g["quaternion"], q, atol=1e-9, err_msg=f"t={t}")
        assert abs(g["fovY"] - fov) < 1e-9


def test_a_saved_path_plays_and_matches_the_python_cameras(page, reference, tmp_path):
    from heritage_nerf.render.camera_path import load_camera_path

    saved = _test_path().save(tmp_path / "path.json")
    path = load_camera_path(saved)
    page.evaluate("t => heritageViewer.loadCameraPath(t)", saved.read_text())
    assert page.evaluate("heritageViewer.getCameraPath()")["keyframes"][1]["time"] == 0.4
    cams, times = path.cameras(SIZE, SIZE), path.frame_times()
    for i in (0, 5, len(cams) - 1):
        page.evaluate("t => { heritageViewer.seek(t); heritageViewer.renderFrame(); }", float(times[i]))
        assert psnr(canvas_rgb(page), ref_rgb(reference, cams[i])) >= MIN_PSNR, f"frame {i}"
    page.evaluate("heritageViewer.seek(0); heritageViewer.play(true)")
    frames = []
    for _ in range(4):
        time.sleep(0.3)
        frames.append(canvas_rgb(page).astype(np.float64))
    page.evaluate("heritageViewer.pause()")
    diffs = [np.abs(a - b).mean() for a, b in zip(frames, frames[1:])]
    assert min(diffs) > 0.5, diffs


def test_record_captures_a_video(page):
    path = _test_path()
    path.duration, path.fps = 0.6, 10.0
    path.keyframes = path.keyframes[:2]
    path.keyframes[1].time = 0.6
    page.evaluate("p => heritageViewer.loadCameraPath(p)", path.to_json())
    r = page.evaluate("heritageViewer.record()")
    assert r["bytes"] > 0 and r["mimeType"].startswith("video/")


def test_ui_overlays_and_path_editor(browser, server):
    page = open_page(browser, server.url, size=600)
    assert page.locator(".hv-stats").is_visible()
    page.wait_for_function("() => document.querySelector('.hv-stats').textContent.includes('fps')")
    assert "triangles" in page.locator(".hv-stats").inner_text()
    add = page.get_by_role("button", name="+ Keyframe")
    add.click()
    cam, c2w, fov = scene_camera(VIEWS[1])
    page.evaluate("([c, f]) => heritageViewer.setCamera({c2w: c, fovY: f})", [c2w, fov])
    add.click()
    kf = page.evaluate("heritageViewer.getCameraPath()")["keyframes"]
    assert len(kf) == 2 and kf[0]["time"] == 0 and kf[1]["time"] == 5
    assert page.locator(".hv-keyframes li").count() == 2
    page.locator(".hv-keyframes li").nth(0).click()
    page.get_by_role("button", name="↓").click()
    kf2 = page.evaluate("heritageViewer.getCameraPath()")["keyframes"]
    assert kf2[1]["position"] == kf[0]["position"]
    page.get_by_role("button", name="Delete").click()
    assert len(page.evaluate("heritageViewer.getCameraPath()")["keyframes"]) == 1
    page.get_by_role("button", name="Play").click()
    assert page.get_by_role("button", name="Pause").is_visible()
    assert not page.errors
    page.close()
    clean = open_page(browser, server.url + "?ui=0", size=200)
    assert clean.locator(".hv-overlay").count() == 0
    clean.close()


def test_missing_asset_shows_a_message(browser, server):
    page = open_page(browser, server.url + "?asset=nothere/", wait=False)
    page.wait_for_selector(".hv-error")
    text = page.locator(".hv-error").inner_text()
    assert "Could not open the asset" in text and "404" in text and "hnerf bake" in text
    with pytest.raises(Exception, match="404"):
        page.evaluate("window.heritageViewer.ready")
    page.close()


@pytest.mark.parametrize("manifest, message", [
    ("{not json", "not valid JSON"),
    ('{"format": "heritage-nerf-asset", "version": 7}', "version 7"),
    ('{"format": "something-else"}', "not a heritage-nerf-asset manifest"),
])
def test_malformed_asset_shows_a_message(browser, tmp_path, manifest, message):
    from heritage_nerf.viewer import serve

    (tmp_path / "manifest.json").write_text(manifest)
    with serve(tmp_path, "127.0.0.1", 0, check=False) as s:
        page = open_page(browser, s.url + "?ui=0", wait=False)
        page.wait_for_selector(".hv-error")
        assert message in page.locator(".hv-error").inner_text()
        page.close()
