"""API end to end: create a project, upload the statue photos, run a pipeline job (tiny preset),
download the capture report, the asset, a 2-second MP4 and the export zip, and check each."""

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
        assert {"capture_report", "metrics", "asset", "video"} <= set(arts)

        report = c.get(arts["capture_report"]).json()
        assert report["ok"] and report["images_registered"] >= 3

        manifest = c.get(arts["asset"]).json()
        assert manifest["format"] == "heritage-nerf-asset"
        for page in manifest["pages"]:
            for key in ("obj", "feat0", "feat1"):
                r = c.get(f"/api/projects/{pid}/asset/{page[key]}")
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
