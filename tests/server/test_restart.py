"""Restart safety: kill -9 the server and its worker during training, start it again: the job is
re-queued, resumes from its checkpoint (the step count continues) and finishes, exactly once."""

from __future__ import annotations

import json
import sqlite3
import time

from server_helpers import Server, lego_scene_project, wait_job

STEPS = 900


def _events(srv: Server, jid: str) -> list[dict]:
    path = srv.data_dir / "jobs" / jid / "events.jsonl"
    return [json.loads(x) for x in path.read_text().splitlines()] if path.exists() else []


def test_kill_9_during_training_then_restart_resumes_from_the_checkpoint(tmp_path, lego_zip):
    srv = Server(tmp_path / "data").start()
    try:
        with srv.client() as c:
            pid = lego_scene_project(c, lego_zip)
            jid = c.post(f"/api/projects/{pid}/jobs", json={"kind": "train", "preset": "tiny", "steps": STEPS,
                                                            "downscale": 2}).json()["id"]
        deadline = time.monotonic() + 180
        while not any(e["type"] == "checkpoint" for e in _events(srv, jid)):
            assert time.monotonic() < deadline, "no checkpoint within 180 s"
            time.sleep(0.3)
        saved = max(e["step"] for e in _events(srv, jid) if e["type"] == "checkpoint")
        srv.kill9()
        with sqlite3.connect(srv.data_dir / "heritage.db") as db:
            assert db.execute("SELECT state FROM jobs WHERE id = ?", (jid,)).fetchone()[0] == "running"

        srv.start()  # the same data dir: the stale lease is found and the job re-queued
        with srv.client() as c:
            job = wait_job(c, jid, timeout=300)
            assert job["state"] == "done", job["error"]
            assert job["attempts"] == 2
            assert job["result"]["stages"]["train"]["step"] == STEPS
            assert [j["id"] for j in c.get(f"/api/projects/{pid}/jobs").json()][-1] == jid
        starts = [e for e in _events(srv, jid) if e["type"] == "started"]
        assert len(starts) == 2 and starts[0]["step"] == 0
        assert starts[1]["resumed"] and starts[1]["step"] >= saved > 0  # continued, not restarted
        finished = [e for e in _events(srv, jid) if e["type"] == "finished"]
        assert len(finished) == 1 and finished[0]["step"] == STEPS  # ran to the end once
        with sqlite3.connect(srv.data_dir / "heritage.db") as db:
            assert db.execute("SELECT COUNT(*) FROM jobs WHERE state IN ('running', 'queued')").fetchone()[0] == 0
    finally:
        srv.stop()
