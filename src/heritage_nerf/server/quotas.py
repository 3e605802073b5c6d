"""Limits that protect the machine: disk quotas (per project, total, free space kept), the queue's
length and the upload rate. Each check raises an ``HTTPException`` whose message says what to do
(the web app shows it): 413 for a full project, 503 with ``Retry-After`` for a full server or
queue, 429 with ``Retry-After`` for too many uploads from one client.
"""

from __future__ import annotations

import errno
import os
import shutil
import threading
import time
from collections import deque
from pathlib import Path

from fastapi import HTTPException

from heritage_nerf.server.config import Quotas

DISK_FULL = (errno.ENOSPC, errno.EDQUOT)
TOTAL_CACHE_SECONDS = 10.0
"""How long the data dir's measured size is reused (walking a large data dir on every upload costs)."""


def dir_bytes(path: Path) -> int:
    """Bytes of the regular files under ``path`` (symbolic links not followed; 0 when absent)."""
    total, stack = 0, [str(path)]
    while stack:
        try:
            with os.scandir(stack.pop()) as it:
                for e in it:
                    try:
                        if e.is_dir(follow_symlinks=False):
                            stack.append(e.path)
                        elif e.is_file(follow_symlinks=False):
                            total += e.stat(follow_symlinks=False).st_size
                    except OSError:  # removed while we walk: not counted
                        pass
        except OSError:
            pass
    return total


def _gb(n: int) -> str:
    return f"{n / (1 << 30):.1f} GB"


def disk_full_error() -> HTTPException:
    """The answer to a write that ran out of space (nothing was kept)."""
    return HTTPException(503, "the server's disk is full: nothing was stored; delete projects or free space on "
                              "the server, then send it again", headers={"Retry-After": "60"})


def is_disk_full(e: BaseException, data_dir: Path | None = None) -> bool:
    """Whether ``e`` is the file system (or SQLite) saying there is no space left. SQLite in WAL
    mode says only "disk I/O error" when it cannot grow its files: with ``data_dir`` given, that
    counts too when the data dir's disk has (almost) no space left."""
    if isinstance(e, OSError) and e.errno in DISK_FULL:
        return True
    if "database or disk is full" in str(e):
        return True
    if data_dir is not None and "disk I/O error" in str(e):
        try:
            return shutil.disk_usage(data_dir).free < (1 << 20)
        except OSError:
            return False
    return False


LOGINS_PER_MINUTE = 10
"""Failed logins one address may make per minute (then 429 until the oldest is a minute old)."""


class Guards:
    """The quota, queue and rate checks of one server (``Platform.guards``)."""

    def __init__(self, quotas: Quotas, data_dir: Path):
        self.q, self.data_dir = quotas, Path(data_dir)
        self._lock = threading.Lock()
        self._total: tuple[float, int] | None = None
        self._uploads: dict[str, deque] = {}
        self._logins: dict[str, deque] = {}

    def project_bytes(self, store, pid: str) -> int:
        """Bytes of project ``pid``: its folder and its jobs' folders."""
        n = dir_bytes(self.data_dir / "projects" / pid)
        return n + sum(dir_bytes(self.data_dir / "jobs" / j["id"]) for j in store.jobs(pid))

    def total_bytes(self) -> int:
        """Bytes of the whole data dir (measured at most every :data:`TOTAL_CACHE_SECONDS`)."""
        with self._lock:
            now = time.monotonic()
            if self._total is None or now - self._total[0] > TOTAL_CACHE_SECONDS:
                self._total = (now, dir_bytes(self.data_dir))
            return self._total[1]

    def check_upload(self, store, pid: str, incoming: int) -> None:
        """Refuse an upload of ``incoming`` bytes that would pass a disk quota."""
        q = self.q
        if q.min_free_bytes and shutil.disk_usage(self.data_dir).free - incoming < q.min_free_bytes:
            raise HTTPException(503, f"the server's disk is nearly full (it keeps {_gb(q.min_free_bytes)} free for "
                                     "running jobs): delete projects or free space on the server, then upload again",
                                headers={"Retry-After": "60"})
        if q.total_bytes and self.total_bytes() + incoming > q.total_bytes:
            raise HTTPException(503, f"the server holds its limit of {_gb(q.total_bytes)} of data: delete projects "
                                     "(or raise --total-quota-gb), then upload again", headers={"Retry-After": "60"})
        if q.project_bytes:
            used = self.project_bytes(store, pid)
            if used + incoming > q.project_bytes:
                raise HTTPException(413, f"this project would hold {_gb(used + incoming)}, past its limit of "
                                         f"{_gb(q.project_bytes)}: delete uploads or old jobs, or raise "
                                         "--project-quota-gb")

    def check_queue(self, store) -> None:
        """Refuse a new job while :attr:`Quotas.max_queued` jobs wait or run."""
        if self.q.max_queued and store.count_jobs(("queued", "running")) >= self.q.max_queued:
            raise HTTPException(503, f"the queue is full ({self.q.max_queued} jobs waiting or running): try again "
                                     "when some have finished", headers={"Retry-After": "30"})

    def check_rate(self, client: str) -> None:
        """Refuse a client's upload past :attr:`Quotas.uploads_per_minute` in the last minute."""
        self._count(self._uploads, client, self.q.uploads_per_minute,
                    "uploads a minute from this address: wait {wait} s (or send more files per upload)")

    def check_login_rate(self, client: str) -> None:
        """Refuse a client's login try past :data:`LOGINS_PER_MINUTE` failed ones in the last
        minute (guessing passwords); :meth:`login_failed` counts a failure."""
        self._count(self._logins, client, LOGINS_PER_MINUTE, "failed logins a minute from this address: "
                    "wait {wait} s", add=False)

    def login_failed(self, client: str) -> None:
        with self._lock:
            self._logins.setdefault(client, deque()).append(time.monotonic())

    def _count(self, table: dict, client: str, limit: int, message: str, add: bool = True) -> None:
        if not limit:
            return
        now = time.monotonic()
        with self._lock:
            seen = table.setdefault(client, deque())
            while seen and now - seen[0] > 60:
                seen.popleft()
            if len(seen) >= limit:
                wait = max(1, int(60 - (now - seen[0])) + 1)
                raise HTTPException(429, f"more than {limit} " + message.format(wait=wait),
                                    headers={"Retry-After": str(wait)})
            if add:
                seen.append(now)
            if len(table) > 10_000:  # many clients: forget the idle ones
                for k in [k for k, v in table.items() if not v or now - v[-1] > 60]:
                    del table[k]
