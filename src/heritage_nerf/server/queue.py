"""The job queue: huey, with its SQLite storage in the data dir or Redis for several machines.

A queue message carries only a job id; the job itself (kind, parameters, state, lease) lives in
the platform database (server/storage.py). That split is what makes the queue safe to lose or
duplicate: huey removes a message when a worker takes it, so a worker killed mid-job loses the
message -- the server notices the job's stale lease and enqueues it again; a message for a job that
is already done or running under a live lease is skipped by the claim (``Store.claim_job``).

Two queues: ``main`` (every job) and ``cuda`` (jobs that asked for ``device: "cuda"``, taken only
by workers started with ``--device cuda``; such a worker also takes ``main`` jobs when idle).
"""

from __future__ import annotations

from huey import RedisHuey, SqliteHuey

from heritage_nerf.server.config import ServerConfig

QUEUE_NAMES = {"main": "hnerf", "cuda": "hnerf-cuda"}
TASK_NAME = "hnerf.run_job"


def queue_for(params: dict) -> str:
    """Which queue a job with these parameters goes to."""
    return "cuda" if str(params.get("device", "")).startswith("cuda") else "main"


class JobQueue:
    """Producer and consumer side of the huey queues.

    Args:
        cfg: server settings (``cfg.queue``: ``""`` for SQLite in the data dir, or a Redis URL).
        handler: ``handler(job_id)`` run by :meth:`work_one` in a worker; None in the web process.
    """

    def __init__(self, cfg: ServerConfig, handler=None):
        self.kind, self.url = cfg.queue_kind, cfg.queue
        self.handler = handler
        self.hueys = {}
        self.tasks = {}
        for key, name in QUEUE_NAMES.items():
            if self.kind == "redis":
                # short blocking reads: a worker polls two queues in turn
                h = RedisHuey(name, url=cfg.queue, results=False, blocking=True, read_timeout=0.5)
            else:
                cfg.data_dir.mkdir(parents=True, exist_ok=True)
                h = SqliteHuey(name, filename=str(cfg.data_dir / "queue.db"), results=False, timeout=60)
            self.hueys[key] = h
            self.tasks[key] = h.task(name=TASK_NAME)(self._run)

    def check(self) -> None:
        """Raise :class:`~heritage_nerf.server.config.ConfigError` when Redis cannot be reached."""
        if self.kind != "redis":
            return
        from redis.exceptions import RedisError

        from heritage_nerf.server.config import ConfigError

        try:
            self.hueys["main"].storage.conn.ping()
        except RedisError as e:
            raise ConfigError(f"cannot reach Redis at {self.url} ({e}): start redis-server there, or fix --queue")

    def _run(self, job_id: str) -> None:
        if self.handler is None:
            raise RuntimeError("this JobQueue has no handler: only workers execute jobs")
        self.handler(job_id)

    def enqueue(self, job: dict) -> None:
        """Put a message for ``job`` (a row from the store) on its queue."""
        self.tasks[job["queue"]](job["id"])

    def pending(self) -> int:
        return sum(h.pending_count() for h in self.hueys.values())

    def work_one(self, queues: list[str]) -> bool:
        """Take the first message of the first non-empty queue in ``queues`` and run it; False when
        all were empty. (One job at a time per worker: training uses every core it is given.)"""
        for key in queues:
            h = self.hueys[key]
            task = h.dequeue()
            if task is not None:
                h.execute(task)
                return True
        return False

    def flush(self) -> None:
        """Drop every message (tests)."""
        for h in self.hueys.values():
            h.flush()
