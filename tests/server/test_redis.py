"""Scale-out: with the Redis queue, two workers take two jobs at once (overlapping running intervals),
and the live channel goes through Redis streams."""

from __future__ import annotations

import json

from server_helpers import Server, lego_scene_project, wait_job
from websockets.sync.client import connect


def test_two_workers_run_two_jobs_concurrently(tmp_path, lego_zip, redis_url):
    srv = Server(tmp_path / "data", workers=2, queue=redis_url).start()
    try:
        with srv.client() as c:
            assert c.get("/api/health").json() == {"ok": True, "version": c.get("/api/health").json()["version"],
                                                   "queue": "redis", "workers": 2}
            pid = lego_scene_project(c, lego_zip)
            jobs = [c.post(f"/api/projects/{pid}/jobs", json={"kind": "train", "preset": "tiny", "steps": 250,
                                                              "downscale": 2}).json()["id"] for _ in range(2)]
            done = [wait_job(c, j, timeout=300) for j in jobs]
        assert [j["state"] for j in done] == ["done", "done"], [j["error"] for j in done]
        (a0, a1), (b0, b1) = ((j["started"], j["finished"]) for j in done)
        assert max(a0, b0) < min(a1, b1), "the two jobs did not run at the same time"
        workers = {json.dumps(j["result"]["stages"]["train"]["step"]) for j in done}
        assert workers == {"250"}
        # the events went through the Redis stream: a late client still gets the history
        url = srv.url.replace("http", "ws") + f"/api/jobs/{jobs[0]}/events"
        with connect(url, open_timeout=30) as ws:
            types = [json.loads(ws.recv(timeout=30))["type"] for _ in range(5)]
        assert types[0] == "job" and "state" in types
    finally:
        srv.stop()
