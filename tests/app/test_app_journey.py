"""The issue's whole journey in one browser session against a real ``hnerf serve`` with a worker:
create a project -> upload the statue photos -> process (pipeline, tiny preset, short options as
tests/server/test_pipeline.py) -> the loss curve grows and preview frames arrive; switch the output
to depth and get a depth frame; change the resolution and get a frame of that size -> the job
ends (bake + orbit video) -> the viewer canvas draws the model -> an annotation placed with a
click is there after a reload -> two keyframes, a 2-second video renders, downloads and decodes
-> export downloads; unzipped and served by ``python -m http.server`` it shows the model.

Slow (several minutes on 2 cores: the capture, training and bake run for real); needs the shared
datasets (skipped, saying so, without them). Screenshots of each page: tests/app/screenshots.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
import time
import urllib.request
import zipfile

import numpy as np
import pytest
from app_helpers import VIEWPORT, new_page
from PIL import Image
from server_helpers import Server, free_port

pytestmark = [pytest.mark.slow, pytest.mark.shared_data]
FPS = 6


@pytest.fixture(scope="module")
def worker_server(tmp_path_factory):
    srv = Server(tmp_path_factory.mktemp("journey") / "data", workers=1).start()
    yield srv
    srv.stop()


def _canvas_rgb(locator) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(locator.screenshot())).convert("RGB")).astype(int)


def _draws_model(rgb: np.ndarray, background) -> float:
    """Share of pixels away from the asset's background colour."""
    bg = np.round(np.asarray(background) * 255)
    return float((np.abs(rgb - bg).max(-1) > 30).mean())


def test_the_whole_journey(browser, worker_server, shots, shared_datasets, tmp_path):
    import av

    photos = sorted((shared_datasets / "vggsfm_examples" / "statue" / "images").glob("*.jpg"))
    if not photos:
        pytest.skip("the statue photos are missing from the shared datasets")
    srv = worker_server
    page = new_page(browser, srv.url + "/#/projects/new")
    page.get_by_label("Title", exact=True).fill("Statue")
    page.get_by_label("Licence / rights").fill("CC-BY-4.0")
    page.get_by_role("button", name="Create project").click()
    page.get_by_role("heading", name="Upload and process").wait_for()
    pid = page.evaluate("location.hash").split("/")[2]

    page.set_input_files("#file-picker", [str(p) for p in photos])
    page.locator(f'[data-uploaded="{len(photos)}"]').wait_for(timeout=120_000)
    assert page.locator("li.upload-done").count() == len(photos)
    page.locator("details.advanced summary").click()  # the settings past the time budget
    for name, value in {"downscale": "2", "bake_views": "0", "max_size": "320", "max_features": "2048",
                        "video_size": "64", "steps": "1500", "minutes": "1.5"}.items():
        page.locator(f'input[name="{name}"]').fill(value)
    page.locator('select[name="preset"]').select_option("tiny")
    page.screenshot(path=shots / "journey-upload.png")
    page.get_by_role("button", name="Process").click()
    page.locator(".job-page").wait_for()
    jid = page.evaluate("location.hash").split("/")[2]

    # training: the curve grows, frames arrive, depth, a new size
    loss = page.locator("figure.chart").first
    page.wait_for_function("() => document.querySelector('figure.chart').dataset.points >= 2", timeout=300_000)
    first = int(loss.get_attribute("data-points"))
    page.wait_for_function(f"() => document.querySelector('figure.chart').dataset.points > {first}", timeout=60_000)
    page.wait_for_function("() => (document.querySelector('.preview-img')?.dataset.frames ?? 0) >= 2", timeout=60_000)
    page.screenshot(path=shots / "training.png")
    page.get_by_label("depth", exact=True).check()
    page.wait_for_function("() => document.querySelector('.preview-img')?.dataset.output === 'depth'", timeout=60_000)
    page.locator('input[name="resolution"]').fill("192")
    page.wait_for_function("() => document.querySelector('.preview-img')?.dataset.width === '192'", timeout=60_000)
    page.wait_for_function("() => document.querySelector('.preview-img').naturalWidth === 192", timeout=10_000)
    page.screenshot(path=shots / "training-depth.png")
    # a lost WebSocket reconnects by itself, and frames come again
    frames = int(page.locator(".preview-img").get_attribute("data-frames"))
    page.evaluate("window.hnerfJobSocket.drop()")
    page.get_by_text("connection lost: reconnecting").wait_for(timeout=5_000)
    page.locator(".conn-open").wait_for(timeout=30_000)
    page.wait_for_function(f"() => document.querySelector('.preview-img').dataset.frames > {frames}", timeout=60_000)
    assert "Achieved: previews took" in page.get_by_test_id("achieved").inner_text()
    # the viewer of a project whose model is still being made says so
    other = new_page(browser, f"{srv.url}/#/projects/{pid}/viewer")
    other.get_by_text("The model is still being made").wait_for(timeout=30_000)
    other.screenshot(path=shots / "viewer-baking.png")
    other.close()

    # the pipeline goes on: bake, the held-out check and the orbit video; then the viewer (which the
    # page would open by itself: stay, to see the job's end)
    page.get_by_role("link", name="Open the viewer").wait_for(timeout=600_000)
    page.get_by_role("button", name="Stay here").click()
    page.get_by_test_id("held-out-metrics").wait_for()
    with srv.client() as c:
        job = c.get(f"/api/jobs/{jid}").json()
        assert job["state"] == "done", job["error"]
        background = c.get(f"/api/projects/{pid}/asset/manifest.json").json()["background"]
    page.get_by_test_id("registered").wait_for()  # the capture report, with its point view
    page.locator(".points-box canvas").wait_for()
    with srv.client() as c:
        scene = c.get(f"/api/projects/{pid}/scene").json()
    assert len(scene["points"]) > 10 and len(scene["points"][0]) == 6 and len(scene["cameras"]) >= 3
    page.locator(".report").scroll_into_view_if_needed()
    page.screenshot(path=shots / "job-done.png")
    page.get_by_role("link", name="Open the viewer").click()
    page.wait_for_function("() => window.hnerfApp && window.hnerfApp.ready === true", timeout=120_000)
    canvas = page.locator(".viewer-box canvas")
    time.sleep(0.5)
    share = _draws_model(_canvas_rgb(canvas), background)
    assert share > 0.005, f"the viewer canvas is (almost) all background: {share:.4f}"

    # an annotation: click on the model (the first pixel the G-buffer says is covered)
    box = canvas.bounding_box()
    spot = page.evaluate("""() => { const e = window.hnerfApp.viewer, c = e.viewer.canvas;
        const w = c.clientWidth, h = c.clientHeight;
        for (let r = 0; r < 0.45; r += 0.03) for (let a = 0; a < 6.3; a += 0.5) {
          const x = w / 2 + r * w * Math.cos(a), y = h / 2 + r * h * Math.sin(a);
          if (e.pick(x, y)) return [x, y]; }
        return null; }""")
    assert spot is not None, "no pixel of the model found"
    page.get_by_role("button", name="Place a hotspot").click()
    page.mouse.click(box["x"] + spot[0], box["y"] + spot[1])
    page.get_by_label("Title", exact=True).fill("Face")
    page.get_by_label("Text", exact=True).fill("the carved face")
    page.get_by_role("button", name="Save annotation").click()
    page.locator(".note-title", has_text="Face").wait_for()
    page.reload()
    page.wait_for_function("() => window.hnerfApp && window.hnerfApp.ready === true", timeout=120_000)
    page.locator(".note-title", has_text="Face").wait_for()
    page.locator(".marker").first.wait_for()
    page.screenshot(path=shots / "viewer.png")

    # two keyframes, a 2-second path; render it; the MP4 downloads and decodes
    page.get_by_role("button", name="+ Keyframe").click()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] / 2 + 150, box["y"] + box["height"] / 2, steps=5)
    page.mouse.up()
    page.get_by_role("button", name="+ Keyframe").click()
    page.locator(".hv-path input[title='duration (s)']").fill("2")
    page.locator(".hv-path input[title='duration (s)']").press("Tab")
    page.locator('select[name="video-size"]').select_option("128")
    page.locator('input[name="video-fps"]').fill(str(FPS))
    page.locator('[data-keyframes="2"]').wait_for()
    page.get_by_role("button", name="Render video").click()
    link = page.get_by_role("link", name="Download the MP4")
    link.wait_for(timeout=300_000)
    with page.expect_download() as dl:
        link.click()
    mp4 = tmp_path / "video.mp4"
    dl.value.save_as(mp4)
    with av.open(str(mp4)) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(frames) == round(2 * FPS) and frames[0].shape[:2] == (128, 128)
    page.screenshot(path=shots / "viewer-video.png")

    # export: the zip, unzipped and served statically, shows the model with the annotation
    with page.expect_download() as dl:
        page.get_by_role("link", name="Export (zip)").click()
    zpath = tmp_path / "export.zip"
    dl.value.save_as(zpath)
    site = tmp_path / "site"
    with zipfile.ZipFile(zpath) as z:
        z.extractall(site)
    assert json.loads((site / "annotations.json").read_text())[0]["title"] == "Face"
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "http.server", str(port), "--bind", "127.0.0.1"], cwd=site,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        url = f"http://127.0.0.1:{port}/index.html"
        for _ in range(100):
            try:
                urllib.request.urlopen(url, timeout=1).close()
                break
            except OSError:
                time.sleep(0.1)
        static = browser.new_page(viewport=VIEWPORT, device_scale_factor=1)
        static.goto(url)
        frame_api = "document.getElementById('hn-viewer').contentWindow.heritageViewer"
        static.wait_for_function(f"() => {frame_api}", timeout=30_000)
        static.evaluate(f"() => {frame_api}.ready")
        time.sleep(0.5)
        rgb = _canvas_rgb(static.frame_locator("#hn-viewer").locator("canvas"))
        assert _draws_model(rgb, background) > 0.005  # a few thousand pixels of model, not background
        assert "Statue" in static.locator("body").inner_text()
        static.screenshot(path=shots / "export.png")
        static.close()
    finally:
        proc.terminate()
        proc.wait(10)
    # a job that fails says why and what to do: two photos are too few to pose
    with srv.client() as c:
        bad = c.post("/api/projects", json={"title": "too few"}).json()["id"]
        for p in photos[:2]:
            assert c.post(f"/api/projects/{bad}/uploads", files=[("files", (p.name, p.read_bytes(), "image/jpeg"))]
                          ).status_code == 200
        job = c.post(f"/api/projects/{bad}/jobs", json={"kind": "pipeline", "preset": "tiny", "max_size": 160}).json()
    page.goto(f"{srv.url}/#/jobs/{job['id']}")
    alert = page.locator(".error", has_text="The job failed")
    alert.wait_for(timeout=120_000)
    text = alert.inner_text()
    assert job["id"] and len(text) > len("The job failed: ") + 10, text  # the reason, then the advice
    page.screenshot(path=shots / "job-failed.png")
    assert not page.errors, page.errors
    page.close()
