"""Job kinds one by one (process -> train -> bake -> render with a viewer camera path), the
project's metadata and annotations CRUD, and deleting a project with its files."""

from __future__ import annotations

import io

from server_helpers import lego_scene_project, wait_job

from heritage_nerf.render.camera_path import orbit_path


def test_train_bake_render_jobs_and_project_crud(platform, lego_zip):
    import av

    with platform.client() as c:
        pid = lego_scene_project(c, lego_zip)
        for body in ({"kind": "train", "preset": "tiny", "steps": 60, "downscale": 2},
                     {"kind": "bake", "bake_views": 0},
                     {"kind": "render", "camera_path": orbit_path([0, 0, 0], 4.0, 2.0, seconds=1.0, fps=4,
                                                                  width=32, height=32).to_json()}):
            job = wait_job(c, c.post(f"/api/projects/{pid}/jobs", json=body).json()["id"], timeout=240)
            assert job["state"] == "done", (body["kind"], job["error"])
        with av.open(io.BytesIO(c.get(job["artifacts"]["video"]).content)) as v:
            frames = [f.to_ndarray(format="rgb24") for f in v.decode(video=0)]
        assert len(frames) == 4 and frames[0].shape == (32, 32, 3)
        assert c.post(f"/api/projects/{pid}/jobs", json={"kind": "render", "camera_path": {"keyframes": 3}}
                      ).status_code == 422

        r = c.put(f"/api/projects/{pid}", json={"title": "Lego", "community": "builders", "licence": "CC-BY-NC"})
        assert r.json()["community"] == "builders"
        a = c.post(f"/api/projects/{pid}/annotations", json={"title": "Bucket", "anchor": [0.1, 0.2, 0.3],
                                                             "camera": {"fovY": 40}}).json()
        assert c.put(f"/api/projects/{pid}/annotations/{a['id']}",
                     json={"title": "Shovel", "anchor": [0, 0, 0]}).json()["title"] == "Shovel"
        assert [x["title"] for x in c.get(f"/api/projects/{pid}/annotations").json()] == ["Shovel"]
        assert c.post(f"/api/projects/{pid}/annotations", json={"title": "x", "anchor": [1, 2]}).status_code == 422
        assert c.delete(f"/api/projects/{pid}/annotations/{a['id']}").status_code == 200
        assert c.delete(f"/api/projects/{pid}/annotations/{a['id']}").status_code == 404

        jobs = [j["id"] for j in c.get(f"/api/projects/{pid}/jobs").json()]
        assert c.delete(f"/api/projects/{pid}").status_code == 200
        assert c.get(f"/api/projects/{pid}").status_code == 404
        assert not (platform.data_dir / "projects" / pid).exists()
        assert not any((platform.data_dir / "jobs" / j).exists() for j in jobs)


def test_a_failing_capture_ends_failed_with_the_reason(platform):
    import numpy as np
    from PIL import Image
    from server_helpers import make_project

    with platform.client() as c:
        pid = make_project(c, "two photos")
        files = []
        for i in range(2):
            buf = io.BytesIO()
            Image.fromarray(np.random.default_rng(i).integers(0, 255, (64, 64, 3), dtype=np.uint8)).save(buf, "JPEG")
            files.append(("files", (f"{i}.jpg", buf.getvalue(), "image/jpeg")))
        assert c.post(f"/api/projects/{pid}/uploads", files=files).status_code == 200
        job = wait_job(c, c.post(f"/api/projects/{pid}/jobs", json={"kind": "pipeline", "preset": "tiny"}).json()["id"])
        assert job["state"] == "failed"
        assert "at least 3" in job["error"] and job["artifacts"] == {}
