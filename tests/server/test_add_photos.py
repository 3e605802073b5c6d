"""More photos for a project (server/extend): a first pipeline on six castle photos, five more
uploaded, then a pipeline with ``add_photos``: the new photos registered into the first scene's
frame, training from the first model, both assets scored on the same held-out photos, and an
annotation placed after the first job in the same place in the second scene's coordinates."""

from __future__ import annotations

import json

import numpy as np
import pytest
from server_helpers import make_project, wait_job

SMALL = {"preset": "tiny", "downscale": 2, "bake_views": 0, "max_size": 320, "max_features": 2048,
         "video": False}


def _jpeg(path, size: int = 640) -> bytes:
    """The photo downscaled (the test server's upload limit is 3 Mpx)."""
    import io

    from PIL import Image

    with Image.open(path) as im:
        im.thumbnail((size, size))
        buf = io.BytesIO()
        im.save(buf, "JPEG", quality=92)
    return buf.getvalue()


def _upload(c, pid, photos):
    files = [("files", (p.name, _jpeg(p), "image/jpeg")) for p in photos]
    r = c.post(f"/api/projects/{pid}/uploads", files=files)
    assert r.status_code == 200, r.text


@pytest.mark.shared_data
def test_photos_added_to_a_project_continue_its_capture_and_model(platform, shared_datasets):
    photos = sorted((shared_datasets / "sceaux_castle" / "images").glob("*.JPG"))
    if len(photos) < 11:
        pytest.skip("the castle photos are missing from the shared datasets")
    with platform.client() as c:
        pid = make_project(c, "Castle, in two visits")
        r = c.post(f"/api/projects/{pid}/jobs", json={"kind": "process", "add_photos": True})
        assert r.status_code == 422 and "use kind pipeline" in r.json()["detail"]
        # nothing to add to before a first capture
        r = c.post(f"/api/projects/{pid}/jobs", json={"kind": "pipeline", "add_photos": True})
        assert r.status_code == 422 and "no scene to add photos to" in r.json()["detail"]
        _upload(c, pid, photos[:6])
        first = wait_job(c, c.post(f"/api/projects/{pid}/jobs", json={"kind": "pipeline", **SMALL}).json()["id"],
                         timeout=600)
        assert first["state"] == "done", first["error"]
        assert c.get(f"/api/projects/{pid}").json()["new_photos"] == 0
        r = c.post(f"/api/projects/{pid}/jobs", json={"kind": "pipeline", "add_photos": True})
        assert r.status_code == 422 and "no new photos" in r.json()["detail"]
        c.post(f"/api/projects/{pid}/annotations", json={"title": "Door", "text": "", "anchor": [0.1, -0.2, 0.05]})

        _upload(c, pid, photos[6:])
        assert c.get(f"/api/projects/{pid}").json()["new_photos"] == 5
        r = c.post(f"/api/projects/{pid}/jobs", json={"kind": "pipeline", "add_photos": True, **SMALL})
        assert r.status_code == 200, r.text
        second = wait_job(c, r.json()["id"], timeout=600)
        assert second["state"] == "done", second["error"]
        stages = second["result"]["stages"]
        report = c.get(second["artifacts"]["capture_report"]).json()
        assert report["images_registered"] == 11
        assert report["extra"]["registration"] == "into the previous reconstruction"
        assert report["extra"]["extended"]["camera_shift"]["max_of_extent"] < 0.01
        assert stages["train"]["started_from"] == first["result"]["stages"]["train"]["run"]
        prev = stages["evaluate"]["previous"]
        assert prev is not None and prev["kept"] in ("previous", "new")
        assert ("previous one stays" in stages["evaluate"]["verdict"]["text"]) == (prev["kept"] == "previous")
        # the labels cover every photo, in upload order after the first six
        labels = stages["process"]["labels"]
        assert sorted(labels.values()) == sorted(p.name for p in photos)
        # the annotation's coordinates mean the same place: the first photos' cameras did not move
        data = platform.data_dir
        t1 = json.loads((data / first["result"]["stages"]["process"]["scene"] / "transforms.json").read_text())
        t2 = json.loads((data / stages["process"]["scene"] / "transforms.json").read_text())
        before = {f["file_path"]: np.array(f["transform_matrix"]) for f in t1["frames"]}
        after = {f["file_path"]: np.array(f["transform_matrix"]) for f in t2["frames"]}
        for k, m in before.items():
            assert np.abs(after[k][:3, 3] - m[:3, 3]).max() < 0.02
        assert t1["aabb"] == t2["aabb"]
        assert c.get(f"/api/projects/{pid}/annotations").json()[0]["anchor"] == [0.1, -0.2, 0.05]
        assert c.get(f"/api/projects/{pid}").json()["new_photos"] == 0
