"""The database and queue contracts in-process: migrations, the claim, leases, re-queueing."""

from __future__ import annotations

import sqlite3
import time

import pytest

from heritage_nerf.server.config import ServerConfig
from heritage_nerf.server.queue import JobQueue, queue_for
from heritage_nerf.server.storage import SCHEMA_VERSION, Store, StoreError


def test_schema_version_and_a_newer_database_is_refused(tmp_path):
    store = Store(tmp_path)
    assert store.migrate() == SCHEMA_VERSION
    Store(tmp_path)  # opening again migrates nothing and keeps the data
    with sqlite3.connect(store.path) as c:
        c.execute("UPDATE schema_version SET version = ?", (SCHEMA_VERSION + 1,))
    with pytest.raises(StoreError, match="upgrade hnerf"):
        Store(tmp_path)


def test_a_job_is_claimed_once_and_a_stale_lease_is_requeued(tmp_path):
    store = Store(tmp_path)
    pid = store.create_project({"title": "t"})["id"]
    job = store.create_job(pid, "train", {}, "main")
    assert store.claim_job(job["id"], "A") is not None
    assert store.claim_job(job["id"], "B") is None  # a duplicate message: skipped
    assert store.heartbeat(job["id"], "A") == {"cancel": False, "pause": False}
    assert store.requeue_stale(60.0) == []  # a live lease stays
    time.sleep(0.05)
    assert [j["id"] for j in store.requeue_stale(0.01)] == [job["id"]]
    assert store.heartbeat(job["id"], "A") is None  # the old holder has lost it
    assert not store.finish_job(job["id"], "A", "done")  # and cannot finish it
    assert store.claim_job(job["id"], "B")["attempts"] == 2
    store.request_cancel(job["id"])
    assert store.heartbeat(job["id"], "B") == {"cancel": True, "pause": False}
    assert store.finish_job(job["id"], "B", "cancelled")
    assert store.job(job["id"])["state"] == "cancelled"
    assert store.claim_job(job["id"], "C") is None


def test_pause_and_resume(tmp_path):
    store = Store(tmp_path)
    pid = store.create_project({"title": "t"})["id"]
    queued = store.create_job(pid, "train", {}, "main")
    assert store.request_pause(queued["id"])["state"] == "paused"  # a queued job: at once
    assert store.claim_job(queued["id"], "A") is None  # its queue message is skipped
    assert store.resume_job(queued["id"])["state"] == "queued"
    job = store.claim_job(queued["id"], "A")
    assert store.resume_job(job["id"]) is None  # running: nothing to resume
    store.request_pause(job["id"])
    assert store.heartbeat(job["id"], "A") == {"cancel": False, "pause": True}
    assert store.finish_job(job["id"], "A", "paused")
    paused = store.job(job["id"])
    assert paused["state"] == "paused" and paused["finished"] is None and paused["lease"] is None
    assert store.resume_job(job["id"])["pause"] == 0
    again = store.claim_job(job["id"], "B")
    assert again["attempts"] == 2 and store.heartbeat(job["id"], "B") == {"cancel": False, "pause": False}
    assert store.finish_job(job["id"], "B", "done")
    assert store.resume_job(job["id"]) is None  # done is final


def test_a_version_1_database_migrates_to_pause(tmp_path):
    from heritage_nerf.server import storage

    with sqlite3.connect(tmp_path / storage.DB_NAME) as c:  # the first release's schema, with a job
        c.executescript(storage.MIGRATIONS[0])
        c.execute("CREATE TABLE schema_version (version INTEGER NOT NULL)")
        c.execute("INSERT INTO schema_version VALUES (1)")
        c.execute("INSERT INTO projects VALUES ('p', '{}', 0, 0)")
        c.execute("INSERT INTO jobs (id, project_id, kind, params, queue, state, progress, result, created) "
                  "VALUES ('j', 'p', 'train', '{}', 'main', 'queued', '{}', '{}', 0)")
    store = Store(tmp_path)
    assert store.job("j")["pause"] == 0 and store.request_pause("j")["state"] == "paused"


def test_huey_sqlite_queue_round_trip(tmp_path):
    ran = []
    cfg = ServerConfig(data_dir=tmp_path)
    producer = JobQueue(cfg)
    consumer = JobQueue(cfg, handler=ran.append)
    producer.enqueue({"id": "abc", "queue": queue_for({"device": "auto"})})
    producer.enqueue({"id": "gpu", "queue": queue_for({"device": "cuda"})})
    assert producer.pending() == 2
    assert consumer.work_one(["main"]) and ran == ["abc"]
    assert not consumer.work_one(["main"])  # a cpu worker never takes the cuda job
    assert consumer.work_one(["cuda", "main"]) and ran == ["abc", "gpu"]
