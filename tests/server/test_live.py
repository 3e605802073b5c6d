"""The live channel: progress events over the WebSocket, a preview frame of the requested size
rendered by the worker between training steps, then cancel (training checkpoints and stops)."""

from __future__ import annotations

import io
import json
import time

import numpy as np
from PIL import Image
from server_helpers import lego_scene_project, wait_job
from websockets.sync.client import connect


def _look_at_column_major(eye, target=(0, 0, 0), up=(0, 0, 1)) -> list[float]:
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    z = (eye - target) / np.linalg.norm(eye - target)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, np.cross(z, x), z, eye
    return m.T.reshape(-1).tolist()  # column-major


def test_progress_preview_frame_and_cancel(platform, lego_zip):
    with platform.client() as c:
        pid = lego_scene_project(c, lego_zip)
        job = c.post(f"/api/projects/{pid}/jobs", json={"kind": "train", "preset": "tiny", "steps": 20000,
                                                        "downscale": 2}).json()
        url = platform.url.replace("http", "ws") + f"/api/jobs/{job['id']}/events"
        got_progress, frame, preview_event = 0, None, None
        with connect(url, open_timeout=30) as ws:
            first = json.loads(ws.recv(timeout=30))
            assert first["type"] == "job" and first["id"] == job["id"]
            ws.send(json.dumps({"preview": {"c2w": "nope"}}))  # a bad request is answered, not dropped
            deadline = time.monotonic() + 120
            asked = False
            while frame is None and time.monotonic() < deadline:
                msg = ws.recv(timeout=60)
                if isinstance(msg, bytes):
                    frame = msg
                    continue
                ev = json.loads(msg)
                if ev["type"] == "error":
                    assert "c2w" in ev["message"]
                if ev["type"] == "progress":
                    got_progress += 1
                    if not asked:
                        ws.send(json.dumps({"preview": {"c2w": _look_at_column_major([2.5, -2.5, 2.0]), "fovY": 40,
                                                        "width": 48, "height": 32, "output": "rgb",
                                                        "model": "continuous"}, "ratio": 0.5}))
                        asked = True
                if ev["type"] == "preview":
                    preview_event = ev
        assert got_progress >= 1 and frame is not None
        img = Image.open(io.BytesIO(frame))
        assert img.format == "PNG" and img.size == (48, 32)
        assert 0.0 <= preview_event["render_share"] <= 1.0 and preview_event["ratio"] == 0.5

        r = c.post(f"/api/jobs/{job['id']}/cancel")
        assert r.status_code == 200
        done = wait_job(c, job["id"], timeout=60)
        assert done["state"] == "cancelled"
        assert c.post(f"/api/jobs/{job['id']}/cancel").status_code == 409
        # the cancelled run kept a checkpoint: its last events say so
        with connect(url, open_timeout=30) as ws:
            events = []
            while True:
                ev = json.loads(ws.recv(timeout=30))
                events.append(ev)
                if ev.get("type") == "state" and ev.get("state") == "cancelled":
                    break
        finished = [e for e in events if e.get("type") == "finished"]
        assert finished and finished[-1]["interrupted"] is True
        assert any(e.get("type") == "checkpoint" and e["step"] == finished[-1]["step"] for e in events)


def test_pause_then_resume_continues_from_the_checkpoint(platform, lego_zip):
    with platform.client() as c:
        pid = lego_scene_project(c, lego_zip, "pause")
        job = c.post(f"/api/projects/{pid}/jobs", json={"kind": "train", "preset": "tiny", "steps": 400,
                                                        "downscale": 2}).json()
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:  # let it train a little
            j = c.get(f"/api/jobs/{job['id']}").json()
            if j["state"] == "running" and j["progress"].get("step", 0) >= 25:
                break
            time.sleep(0.3)
        r = c.post(f"/api/jobs/{job['id']}/pause")
        assert r.status_code == 200, r.text
        paused = wait_job(c, job["id"], states=("paused", "done", "failed"), timeout=60)
        assert paused["state"] == "paused"
        assert c.post(f"/api/jobs/{job['id']}/pause").status_code == 409  # already paused
        step = paused["progress"]["step"]
        assert 0 < step < 400
        time.sleep(1.5)
        assert c.get(f"/api/jobs/{job['id']}").json()["state"] == "paused"  # it stays paused
        r = c.post(f"/api/jobs/{job['id']}/resume")
        assert r.status_code == 200 and r.json()["state"] == "queued"
        assert c.post(f"/api/jobs/{job['id']}/resume").status_code == 409  # queued: nothing to resume
        done = wait_job(c, job["id"], timeout=240)
        assert done["state"] == "done", done["error"]
        assert done["attempts"] == 2 and done["result"]["stages"]["train"]["step"] == 400
        events = (platform.data_dir / "jobs" / job["id"] / "events.jsonl").read_text().splitlines()
        started = [json.loads(e) for e in events if '"type": "started"' in e]
        assert started[-1]["resumed"] is True and started[-1]["step"] >= step - 5  # from the checkpoint
        assert "NaN" not in "".join(events) and "Infinity" not in "".join(events)
