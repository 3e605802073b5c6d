"""Restart safety. A worker killed with -9 mid-training: the server re-queues its job when the
lease goes stale, a new worker resumes it. Then server and worker killed with -9 together, and
``hnerf serve`` started again: the job resumes from its checkpoint (the step count continues) and
finishes, exactly once. And Ctrl-C: the job checkpoints and goes back to the queue."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import time

from server_helpers import Server, children, lego_scene_project, wait_job

STEPS = 1200


def _events(srv: Server, jid: str) -> list[dict]:
    path = srv.data_dir / "jobs" / jid / "events.jsonl"
    return [json.loads(x) for x in path.read_text().splitlines()] if path.exists() else []


def _wait_event(srv: Server, jid: str, pred, timeout: float = 180) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        hit = [e for e in _events(srv, jid) if pred(e)]
        if hit:
            return hit[-1]
        time.sleep(0.3)
    raise AssertionError(f"no such event within {timeout} s; events: {_events(srv, jid)[-5:]}")


def _state(srv: Server, jid: str) -> str:
    with sqlite3.connect(srv.data_dir / "heritage.db") as db:
        return db.execute("SELECT state FROM jobs WHERE id = ?", (jid,)).fetchone()[0]


def test_kill_9_worker_then_server_resumes_from_checkpoints_and_finishes_once(tmp_path, lego_zip):
    srv = Server(tmp_path / "data").start()
    try:
        with srv.client() as c:
            pid = lego_scene_project(c, lego_zip)
            jid = c.post(f"/api/projects/{pid}/jobs", json={"kind": "train", "preset": "tiny", "steps": STEPS,
                                                            "downscale": 2}).json()["id"]
        first = _wait_event(srv, jid, lambda e: e["type"] == "checkpoint")["step"]
        for w in children(srv.proc.pid):  # the worker alone dies; the server notices its stale lease
            os.kill(w, signal.SIGKILL)
        second = _wait_event(srv, jid, lambda e: e["type"] == "started" and e["step"] > 0)
        assert second["resumed"] and second["step"] >= first
        saved = _wait_event(srv, jid, lambda e: e["type"] == "checkpoint" and e["step"] > second["step"])["step"]
        srv.kill9()  # now everything at once
        assert _state(srv, jid) == "running"  # as the dead processes left it

        srv.start()  # the same data dir: the stale lease is found and the job re-queued
        with srv.client() as c:
            job = wait_job(c, jid, timeout=300)
            assert job["state"] == "done", job["error"]
            assert job["attempts"] == 3
            assert job["result"]["stages"]["train"]["step"] == STEPS
            assert len(c.get(f"/api/projects/{pid}/jobs").json()) == 2  # the process job and this one
        starts = [e["step"] for e in _events(srv, jid) if e["type"] == "started"]
        assert len(starts) == 3 and starts[0] == 0 and starts[1] >= first and starts[2] >= saved > first
        finished = [e for e in _events(srv, jid) if e["type"] == "finished"]
        assert len(finished) == 1 and finished[0]["step"] == STEPS  # ran to the end once
        with sqlite3.connect(srv.data_dir / "heritage.db") as db:
            assert db.execute("SELECT COUNT(*) FROM jobs WHERE state IN ('running', 'queued')").fetchone()[0] == 0
    finally:
        srv.stop()


def test_ctrl_c_checkpoints_the_running_job_and_hands_it_back(tmp_path, lego_zip):
    srv = Server(tmp_path / "data").start()
    try:
        with srv.client() as c:
            pid = lego_scene_project(c, lego_zip)
            jid = c.post(f"/api/projects/{pid}/jobs", json={"kind": "train", "preset": "tiny", "steps": 50000,
                                                            "downscale": 2}).json()["id"]
        _wait_event(srv, jid, lambda e: e["type"] == "progress")
        workers = children(srv.proc.pid)
        srv.proc.send_signal(signal.SIGINT)
        assert srv.proc.wait(60) == 0
        assert not any(os.path.exists(f"/proc/{w}") and "zombie" not in open(f"/proc/{w}/status").read().lower()
                       for w in workers)
        assert _state(srv, jid) == "queued"  # handed back, not left running
        fin = [e for e in _events(srv, jid) if e["type"] == "finished"]
        assert fin and fin[-1]["interrupted"]
        assert any(e["type"] == "checkpoint" and e["step"] == fin[-1]["step"] for e in _events(srv, jid))
    finally:
        srv.stop()
