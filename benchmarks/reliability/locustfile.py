"""Locust users of the load run (benchmarks/reliability/load.py starts locust on this file).

Each simulated user creates a project, uploads ``HNERF_PHOTOS`` photos in batches of 10 (the
batches of all users in parallel), then polls its project's jobs and the job list while holding
a job's WebSocket open. The host is the platform; ``HNERF_TOKEN`` is its token (if any);
``HNERF_JOB`` a running training job whose events the WebSocket follows.
"""

from __future__ import annotations

import io
import os
import random
import threading

import numpy as np
from locust import HttpUser, between, task
from PIL import Image

PHOTOS = int(os.environ.get("HNERF_PHOTOS", "40"))
TOKEN = os.environ.get("HNERF_TOKEN", "")
JOB = os.environ.get("HNERF_JOB", "")


def _photo(seed: int) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(np.random.default_rng(seed).integers(0, 255, (96, 128, 3), dtype=np.uint8)).save(
        buf, "JPEG", quality=90)
    return buf.getvalue()


class MuseumUser(HttpUser):
    """One member of the team: a project of photos, then watching the jobs."""

    wait_time = between(0.5, 1.5)

    def on_start(self):
        if TOKEN:
            self.client.headers["Authorization"] = f"Bearer {TOKEN}"
        r = self.client.post("/api/projects", json={"title": "load", "place": "bench"}, name="POST /api/projects")
        self.pid = r.json()["id"]
        seed = random.randrange(1 << 30)
        for start in range(0, PHOTOS, 10):
            batch = range(start, min(PHOTOS, start + 10))
            files = [("files", (f"p{i}.jpg", _photo(seed + i), "image/jpeg")) for i in batch]
            self.client.post(f"/api/projects/{self.pid}/uploads", files=files, name="POST /api/projects/{id}/uploads")
        self.ws_stop = threading.Event()
        if JOB:
            threading.Thread(target=self._hold_ws, daemon=True).start()

    def _hold_ws(self):
        import websocket  # websocket-client (a locust dependency)

        url = self.host.replace("http", "ws") + f"/api/jobs/{JOB}/events" + (f"?token={TOKEN}" if TOKEN else "")
        try:
            ws = websocket.create_connection(url, timeout=10)
            while not self.ws_stop.is_set():
                try:
                    ws.recv()
                except websocket.WebSocketTimeoutException:
                    pass
            ws.close()
        except Exception as e:  # noqa: BLE001  (reported as a locust failure)
            self.environment.events.request.fire(request_type="WS", name="WS /api/jobs/{id}/events",
                                                 response_time=0, response_length=0, exception=e)

    def on_stop(self):
        self.ws_stop.set()

    @task(4)
    def poll_jobs(self):
        self.client.get(f"/api/projects/{self.pid}/jobs", name="GET /api/projects/{id}/jobs")

    @task(2)
    def poll_job(self):
        if JOB:
            self.client.get(f"/api/jobs/{JOB}", name="GET /api/jobs/{id}")

    @task(1)
    def list_projects(self):
        self.client.get("/api/projects", name="GET /api/projects")

    @task(1)
    def list_uploads(self):
        self.client.get(f"/api/projects/{self.pid}/uploads", name="GET /api/projects/{id}/uploads")
