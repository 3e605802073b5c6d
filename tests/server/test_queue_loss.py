"""Regression (found by the reliability bench): a job waiting in the Redis queue when Redis was
restarted (no persistence) stayed ``queued`` for ever: its message was gone and only a server
start re-sent messages. The reaper now re-sends them whenever the queue holds fewer messages than
there are queued jobs."""

from __future__ import annotations

from heritage_nerf.server.app import reap
from heritage_nerf.server.channel import make_channel
from heritage_nerf.server.config import ServerConfig
from heritage_nerf.server.deps import Platform
from heritage_nerf.server.queue import JobQueue
from heritage_nerf.server.storage import Store


def _platform(tmp_path, queue: str = "") -> Platform:
    cfg = ServerConfig(data_dir=tmp_path / "data", queue=queue)
    return Platform(cfg, Store(cfg.data_dir, wal=not queue), JobQueue(cfg), make_channel(cfg))


def _lost_messages_are_sent_again(p: Platform) -> None:
    p.queue.flush()
    pid = p.store.create_project({"title": "q"})["id"]
    jobs = [p.store.create_job(pid, "train", {}, "main") for _ in range(2)]
    for j in jobs:
        p.queue.enqueue(j)
    assert reap(p) == [] and p.queue.pending() == 2  # nothing lost: nothing sent twice
    p.queue.flush()  # what a Redis restart without persistence does
    assert sorted(reap(p)) == sorted(j["id"] for j in jobs)
    assert p.queue.pending() == 2


def test_redis_restart_losing_messages(tmp_path, redis_url):
    _lost_messages_are_sent_again(_platform(tmp_path, redis_url))


def test_sqlite_queue_losing_messages(tmp_path):
    _lost_messages_are_sent_again(_platform(tmp_path))


def test_a_job_survives_its_live_channel_going_down(tmp_path):
    """Regression (the same bench run): with Redis down, publishing a live event raised inside the
    training's event sink and the job failed, then its final state could not be published either
    and it was left running. Events are best effort now; the job's state is in the database."""
    from server_helpers import free_port

    from heritage_nerf.server.jobs import JobContext, JobRunner

    cfg = ServerConfig(data_dir=tmp_path / "data", queue=f"redis://127.0.0.1:{free_port()}/0")  # nobody there
    store = Store(cfg.data_dir, wal=False)
    runner = JobRunner(cfg, store, make_channel(cfg))
    pid = store.create_project({"title": "c"})["id"]
    job = store.create_job(pid, "train", {}, "main")
    ctx = JobContext(runner, job, "lease")
    ctx.publish({"type": "state", "state": "done", "error": None})  # raised redis.ConnectionError before


def test_preview_requests_with_the_channel_down_are_none(tmp_path):
    """The same Redis restart: the training's poll for preview requests raised and failed the job."""
    from server_helpers import free_port

    from heritage_nerf.server.jobs import JobContext, JobRunner
    from heritage_nerf.server.stages import _preview_request

    cfg = ServerConfig(data_dir=tmp_path / "data", queue=f"redis://127.0.0.1:{free_port()}/0")
    store = Store(cfg.data_dir, wal=False)
    pid = store.create_project({"title": "p"})["id"]
    ctx = JobContext(JobRunner(cfg, store, make_channel(cfg)), store.create_job(pid, "train", {}, "main"), "l")
    assert _preview_request(ctx) is None
