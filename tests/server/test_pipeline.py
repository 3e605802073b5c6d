"""API end to end: create a project, upload the statue photos, run a pipeline job (tiny preset),
download the capture report, the asset, the 2-second MP4 of the render job the pipeline queued
when it was done, and the export zip, and check each; the held-out evaluation, the views, and
that every stage reported a fraction and an ETA."""

from __future__ import annotations

import io
import json
import zipfile

import pytest
from server_helpers import make_project, wait_job

FPS, SECONDS = 6, 2.0


@pytest.mark.shared_data
def test_photos_to_asset_video_and_export(platform, shared_datasets):
    import av

    photos = sorted((shared_datasets / "vggsfm_examples" / "statue" / "images").glob("*.jpg"))
    if not photos:
        pytest.skip("statue photos missing from the shared datasets")
    with platform.client() as c:
        pid = make_project(c, "Statue")
        files = [("files", (p.name, p.read_bytes(), "image/jpeg")) for p in photos]
        r = c.post(f"/api/projects/{pid}/uploads", files=files)
        assert r.status_code == 200, r.text
        assert len(r.json()["files"]) == len(photos)
        r = c.post(f"/api/projects/{pid}/jobs", json={"kind": "pipeline", "preset": "tiny", "downscale": 2,
                                                      "bake_views": 0,
                                                      "max_size": 320, "max_features": 2048, "video_size": 64,
                                                      "video_fps": FPS, "video_seconds": SECONDS})
        assert r.status_code == 200, r.text
        job = wait_job(c, r.json()["id"], timeout=600)
        assert job["state"] == "done", job["error"]
        assert job["progress"]["fraction"] == 1.0
        arts = job["artifacts"]
        assert {"capture_report", "metrics", "asset", "evaluation"} <= set(arts) and "video" not in arts
        _check_progress_and_evaluation(platform, c, pid, job, len(photos))
        # the bake's weak regions (issue 31): counted in the result, listed by the route, thumbnails served
        weak = job["result"]["stages"]["bake"]["weak_regions"]
        listed = c.get(f"/api/projects/{pid}/weak-regions").json()
        assert isinstance(weak, int) and listed["count"] == weak == len(listed["regions"])
        for reg in listed["regions"]:
            assert c.get(reg["thumbnail_url"]).content[:8] == b"\x89PNG\r\n\x1a\n" and reg["advice"].startswith("Take more")
        # the video follows as a render job of its own, planned from this asset's measured render rate
        video_job = wait_job(c, job["result"]["video_job"], timeout=300)
        assert video_job["kind"] == "render" and video_job["state"] == "done", video_job["error"]
        assert video_job["params"]["after"] == job["id"]
        rate = job["result"]["stages"]["evaluate"]["render_s_per_mpix"]
        assert rate > 0 and video_job["params"]["render_s_per_mpix"] == rate
        frames = round(FPS * SECONDS)
        want = frames * 64 * 64 / 1e6 * rate + 15.0  # server/plan.video_seconds, RATES["fixed"]
        assert video_job["result"]["plan"]["estimates"]["render"] == pytest.approx(want, rel=1e-6)
        assert video_job["id"] in [j["id"] for j in c.get(f"/api/projects/{pid}/jobs").json()]
        _check_stage_events(platform, video_job, ("render",))
        arts["video"] = video_job["artifacts"]["video"]

        r = c.get(arts["capture_report"])
        report = r.json()
        assert report["ok"] and report["images_registered"] >= 3
        assert str(platform.data_dir) not in r.text and "/tmp/" not in r.text  # no server paths

        manifest = c.get(arts["asset"]).json()
        assert manifest["format"] == "heritage-nerf-asset"
        for page in manifest["pages"]:
            for name in (page["mesh"], page["feat0"], page["feat1"]):
                r = c.get(f"/api/projects/{pid}/asset/{name}")
                assert r.status_code == 200 and len(r.content) > 0
        assert c.get(f"/api/projects/{pid}/asset/mlp.json").json()
        assert c.get(f"/api/projects/{pid}/asset/..%2Fheritage.db").status_code == 404

        video = c.get(arts["video"])
        assert video.status_code == 200
        with av.open(io.BytesIO(video.content)) as container:
            frames = sum(1 for _ in container.decode(video=0))
        assert frames == round(FPS * SECONDS)

        c.post(f"/api/projects/{pid}/annotations", json={"title": "Face", "text": "carved", "anchor": [0, 0, 0.1]})
        r = c.get(f"/api/projects/{pid}/export")
        assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
        with zipfile.ZipFile(io.BytesIO(r.content)) as z:
            names = set(z.namelist())
            assert "index.html" in names and "asset/manifest.json" in names
            assert json.loads(z.read("metadata.json"))["title"] == "Statue"
            assert json.loads(z.read("annotations.json"))[0]["title"] == "Face"
        assert c.get("/api/health").json()["workers"] == 1


@pytest.mark.shared_data
def test_rgbd_zip_is_kept_as_one_capture_and_processed(platform, shared_datasets, tmp_path):
    src = shared_datasets / "7scenes_redkitchen_tsdf_fusion" / "data"
    if not src.is_dir():
        pytest.skip(f"{src} missing")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.write(src / "camera-intrinsics.txt", "kitchen/camera-intrinsics.txt")
        for i in range(0, 40, 10):
            for ext in ("color.jpg", "depth.png", "pose.txt"):
                z.write(src / f"frame-{i:06d}.{ext}", f"kitchen/frame-{i:06d}.{ext}")
    with platform.client() as c:
        pid = make_project(c, "Kitchen")
        files = [("files", ("kitchen.zip", buf.getvalue(), "application/zip"))]
        r = c.post(f"/api/projects/{pid}/uploads", files=files)
        assert r.status_code == 200, r.text
        assert [f["kind"] for f in r.json()["files"]] == ["rgbd"]
        job = c.post(f"/api/projects/{pid}/jobs", json={"kind": "process", "max_size": 160}).json()
        job = wait_job(c, job["id"], timeout=300)
        assert job["state"] == "done", job["error"]
        report = c.get(job["artifacts"]["capture_report"]).json()
        assert report["source"] == "rgbd" and report["images_registered"] == 4


def _check_progress_and_evaluation(platform, c, pid: str, job: dict, n_photos: int) -> None:
    """Every stage sent fractions and ETAs (numbers, never NaN); the photos held out (1 in 8) were
    scored, each beside its render; the scene's views and the asset's views.json match."""
    _check_stage_events(platform, job, ("process", "train", "bake", "evaluate"))
    plan = job["result"]["plan"]
    assert {c["name"] for c in plan["choices"]} >= {"budget", "preset", "downscale", "minutes"}
    assert all(c["why"] for c in plan["choices"])
    ev = job["result"]["stages"]["evaluate"]
    held = (n_photos + 7) // 8
    assert ev["views"] == held and ev["held_out"] is True
    assert 5 < ev["metrics"]["psnr"] < 60 and 0 <= ev["metrics"]["ssim"] <= 1 and ev["metrics"]["lpips"] >= 0
    assert ev["verdict"]["label"] in ("good", "fair", "poor", "failed") and ev["verdict"]["text"]
    for i in range(held):
        r = c.get(f"/api/jobs/{job['id']}/evaluation/{i}")
        assert r.status_code == 200 and r.headers["content-type"] == "image/jpeg"
    assert c.get(f"/api/jobs/{job['id']}/evaluation/{held}").status_code == 404
    views = c.get(f"/api/projects/{pid}/views").json()
    assert [v["split"] for v in views["views"]].count("test") == held
    assert all(v["label"].endswith(".jpg") for v in views["views"])  # the names the user uploaded
    r = c.get(f"/api/projects/{pid}/views/0/photo?size=64")
    assert r.status_code == 200 and r.headers["content-type"] == "image/jpeg"
    asset_views = c.get(f"/api/projects/{pid}/asset/views.json").json()
    assert asset_views["views"][0]["c2w"] == views["views"][0]["c2w"]


def _check_stage_events(platform, job: dict, stages: tuple[str, ...]) -> None:
    """Each of the job's ``stages`` sent fractions and ETAs (numbers, never NaN); it ended at 1."""
    lines = (platform.data_dir / "jobs" / job["id"] / "events.jsonl").read_text()
    assert "NaN" not in lines and "Infinity" not in lines
    events = [json.loads(x) for x in lines.splitlines()]
    progress = [e for e in events if e["type"] == "job_progress"]
    if "render" not in stages:  # a pipeline leaves the video to a job of its own
        assert "render" not in {e["stage_name"] for e in progress}
    for stage in stages:
        mine = [e for e in progress if e["stage_name"] == stage]
        assert any(0 < e["stage_fraction"] <= 1 for e in mine), stage
        assert any(isinstance(e["stage_eta"], (int, float)) for e in mine), stage
        assert all(isinstance(e["eta"], (int, float)) or e["eta"] is None for e in mine)
    overall = [e["fraction"] for e in progress]
    assert overall[-1] == 1.0 and max(overall) == 1.0
