"""Issue 20's acceptance journey: the first real capture, as a user meets it, at the defaults.

A real ``hnerf serve`` as ``make serve`` starts it (one worker, torch's threads, the default
heartbeat and checkpoint interval) and Chromium: create a project, upload the 11 sceaux castle
photos with the file picker, press "Process" without touching a setting, watch the job page, and
let it open the viewer. Asserted:

- the whole job (capture, training, bake, evaluation) within ``BOUND_MINUTES`` (15; times
  ``$HNERF_JOURNEY_SLACK`` on a machine shared with other work -- the default 1 is the issue's bound),
  and the orbit video afterwards as a render job of its own, which the project page lists;
- every stage showed a fraction and an ETA on the page (numbers, not "–"), and every stage sent
  them in its events;
- the preview opened at the first training photo's camera with that photo beside it and its PSNR;
- the plan says what was chosen and why; the held-out PSNR / SSIM / LPIPS are shown (job page and
  viewer page);
- the viewer opened by itself at the first photo's camera, and its canvas is not blank.

Screenshots (1280 x 800) go to the screenshot folder: ``first-capture-training.png`` (the job page
mid-training) and ``first-capture-viewer.png`` (the finished viewer) are the README's
(scripts/readme_screenshots.sh). Slow (about 15 minutes on 2 cores); needs the shared datasets.
"""

from __future__ import annotations

import io
import json
import os
import time

import numpy as np
import pytest
from app_helpers import new_page
from PIL import Image
from server_helpers import Server

pytestmark = [pytest.mark.slow, pytest.mark.shared_data]
BOUND_MINUTES = 15.0
STAGES = ("process", "train", "bake", "evaluate")


@pytest.fixture(scope="module")
def user_server(tmp_path_factory):
    srv = Server(tmp_path_factory.mktemp("first-capture") / "data", workers=1, defaults=True).start()
    yield srv
    srv.stop()


def _sample(page, seen: dict) -> None:
    """Record, per stage, whether the page showed its fraction and its ETA as numbers."""
    info = page.evaluate("""() => {
        const t = (id) => document.querySelector(`[data-testid="${id}"]`)?.textContent ?? null;
        return {stage: t('stage'), fraction: t('stage-fraction'), eta: t('stage-eta'), overall: t('overall-eta')}; }""")
    if not info["stage"]:
        return
    s = seen.setdefault(info["stage"], {"fraction": False, "eta": False, "overall_eta": False})
    s["fraction"] |= bool(info["fraction"] and info["fraction"].rstrip(" %").isdigit())
    s["eta"] |= bool(info["eta"] and info["eta"][0].isdigit())
    s["overall_eta"] |= bool(info["overall"] and any(ch.isdigit() for ch in info["overall"]))


def test_first_capture_at_the_defaults(browser, user_server, shots, shared_datasets):
    photos = sorted((shared_datasets / "sceaux_castle" / "images").glob("*.JPG"))
    if len(photos) != 11:
        pytest.skip("the 11 sceaux castle photos are missing from the shared datasets")
    slack = float(os.environ.get("HNERF_JOURNEY_SLACK", "1"))
    srv = user_server
    page = new_page(browser, srv.url + "/#/projects/new")
    page.get_by_label("Title", exact=True).fill("Château de Sceaux")
    page.get_by_label("Object or practice").fill("The castle's façade")
    page.get_by_label("Licence / rights").fill("© 2012 Pierre Moulon (openMVG sample)")
    page.get_by_role("button", name="Create project").click()
    page.get_by_role("heading", name="Upload and process").wait_for()
    pid = page.evaluate("location.hash").split("/")[2]
    page.set_input_files("#file-picker", [str(p) for p in photos])
    page.locator('[data-uploaded="11"]').wait_for(timeout=300_000)
    t0 = time.monotonic()
    page.get_by_role("button", name="Process").click()  # every setting at its default
    page.locator(".job-page").wait_for()
    jid = page.evaluate("location.hash").split("/")[2]

    seen: dict = {}
    shot_training = False
    preview_ok = False
    deadline = t0 + 60 * BOUND_MINUTES * slack + 120
    while time.monotonic() < deadline:
        if "/viewer" in page.evaluate("location.hash"):
            break  # the job page opened the viewer: the job is done
        _sample(page, seen)
        state = page.evaluate("document.querySelector('.badge')?.textContent")
        assert state not in ("failed", "cancelled"), page.locator(".error").all_inner_texts()
        stage = seen and page.evaluate("document.querySelector('[data-testid=\"stage\"]')?.textContent")
        if stage == "training" and not preview_ok:
            img = page.locator(".preview-img")
            psnr = img.get_attribute("data-psnr") if img.count() else None
            if psnr:
                # the preview is at the first training photo, the photo beside, its PSNR in words
                assert page.get_by_test_id("preview-view").input_value() == "0"
                assert page.locator(".preview-photo img").count() == 1
                assert "dB" in page.get_by_test_id("preview-psnr").inner_text()
                assert float(img.get_attribute("data-width")) == 256  # the default preview size
                preview_ok = True
        if stage == "training" and preview_ok and not shot_training:
            frac = page.get_by_test_id("stage-fraction").inner_text().rstrip(" %")
            if frac.isdigit() and int(frac) >= 40:
                page.get_by_test_id("plan").wait_for()
                page.screenshot(path=shots / "first-capture-training.png")
                shot_training = True
        time.sleep(1.0)
    minutes = (time.monotonic() - t0) / 60
    assert "/viewer" in page.evaluate("location.hash"), f"no viewer after {minutes:.1f} minutes"

    with srv.client() as c:
        job = c.get(f"/api/jobs/{jid}").json()
    assert job["state"] == "done", job["error"]
    spent = sum(job["result"]["seconds"].values()) / 60
    assert spent <= BOUND_MINUTES * slack, f"the job took {spent:.1f} min (bound {BOUND_MINUTES} x {slack})"
    # every stage reported a fraction and an ETA: on the page, and in its events
    for label in ("capture", "training", "bake", "evaluation"):
        assert label in seen and seen[label]["fraction"] and seen[label]["eta"], (label, seen)
    assert any(s["overall_eta"] for s in seen.values())
    events = [json.loads(x) for x in (srv.data_dir / "jobs" / jid / "events.jsonl").read_text().splitlines()]
    for stage in STAGES:
        mine = [e for e in events if e["type"] == "job_progress" and e.get("stage_name") == stage]
        assert any(0 < e["stage_fraction"] <= 1 for e in mine) and any(e["stage_eta"] is not None for e in mine), stage
    assert preview_ok and shot_training
    plan = job["result"]["plan"]
    assert {ch["name"] for ch in plan["choices"]} >= {"budget", "max_size", "preset", "downscale", "minutes"}

    # the viewer: opened by itself, at the first training photo's camera, not blank; the metrics beside
    page.wait_for_function("() => window.hnerfApp && window.hnerfApp.ready === true", timeout=120_000)
    with srv.client() as c:
        views = c.get(f"/api/projects/{pid}/asset/views.json").json()
        background = c.get(f"/api/projects/{pid}/asset/manifest.json").json()["background"]
    cam = page.evaluate("window.hnerfApp.viewer.viewer.getCamera()")
    assert np.allclose(cam["c2w"], views["views"][0]["c2w"], atol=1e-4)
    assert page.locator(".hv-views select option").count() == len(views["views"])
    time.sleep(1.0)
    rgb = np.asarray(Image.open(io.BytesIO(page.locator(".viewer-box canvas").screenshot())).convert("RGB")).astype(int)
    bg = np.round(np.asarray(background) * 255)
    covered = float((np.abs(rgb - bg).max(-1) > 30).mean())
    assert covered > 0.2, f"the viewer canvas is (almost) all background: {covered:.3f}"
    assert rgb.std() > 10, "the viewer canvas is one flat colour"
    metrics = page.get_by_test_id("held-out-metrics")
    metrics.wait_for()
    ev = job["result"]["stages"]["evaluate"]
    assert ev["views"] == 2 and ev["held_out"] is True  # 1 in 8 of 11 photos: the 1st and the 9th
    assert f"{ev['metrics']['psnr']:.2f} dB" in metrics.inner_text()
    assert page.get_by_test_id("verdict").inner_text()
    page.screenshot(path=shots / "first-capture-viewer.png")
    # the video: a render job of its own, queued when the pipeline finished, listed on the project page
    video_jid = job["result"]["video_job"]
    with srv.client() as c:
        for _ in range(900):
            video = c.get(f"/api/jobs/{video_jid}").json()
            if video["state"] not in ("queued", "running"):
                break
            time.sleep(1.0)
    assert video["state"] == "done" and video["artifacts"]["video"], video["error"]
    assert video["params"]["after"] == jid
    page.goto(srv.url + f"/#/projects/{pid}")
    page.locator(".video-download").wait_for()
    # the finished job page, at a desktop width and on a phone: the stage list one line per stage
    for width, height, name in ((1280, 800, "first-capture-job.png"), (390, 844, "first-capture-job-phone.png")):
        page.set_viewport_size({"width": width, "height": height})
        page.goto(srv.url + f"/#/jobs/{jid}")
        page.get_by_test_id("verdict").wait_for()
        rows = page.locator(".stage-list li")
        tops = [rows.nth(i).bounding_box()["y"] for i in range(rows.count())]
        assert len(tops) >= 4 and all(b > a for a, b in zip(tops, tops[1:])), (width, tops)
        overflow = page.evaluate("document.documentElement.scrollWidth")
        assert overflow <= width, f"the job page is {overflow} px wide at a {width} px viewport"
        page.screenshot(path=shots / name, full_page=True)
    page.set_viewport_size({"width": 1280, "height": 800})
    print(f"\nfirst capture: {spent:.1f} min of stages ({minutes:.1f} min wall), held-out PSNR "
          f"{ev['metrics']['psnr']:.2f} dB, SSIM {ev['metrics']['ssim']:.3f}, LPIPS {ev['metrics']['lpips']:.3f}; "
          f"seconds per stage {job['result']['seconds']}")
    assert not page.errors, page.errors
