"""Limits that protect the machine: per-project and total quotas, the free space kept, the queue's
length, the upload rate, and a real full disk (a small tmpfs) -- each refusal a 4xx / 503 with a
message, and nothing stored."""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import sqlite3
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from heritage_nerf.server.app import create_app
from heritage_nerf.server.config import Quotas, ServerConfig


def _jpeg(seed: int, size: int = 96) -> bytes:
    buf = io.BytesIO()
    rng = np.random.default_rng(seed)
    Image.fromarray(rng.integers(0, 255, (size, size, 3), dtype=np.uint8)).save(buf, "JPEG", quality=95)
    return buf.getvalue()


@contextlib.contextmanager
def _client(data_dir: Path, **quotas):
    q = Quotas(**{"min_free_bytes": 0, **quotas})
    with TestClient(create_app(ServerConfig(data_dir=data_dir, quotas=q)), base_url="http://localhost") as c:
        yield c


def _stored(data_dir: Path, pid: str) -> tuple[int, int]:
    """(files under the project's uploads, upload rows in the database)."""
    d = data_dir / "projects" / pid / "uploads"
    files = [p for p in d.rglob("*") if p.is_file()] if d.exists() else []
    with sqlite3.connect(data_dir / "heritage.db") as db:
        return len(files), db.execute("SELECT COUNT(*) FROM uploads WHERE project_id = ?", (pid,)).fetchone()[0]


def _upload(c, pid: str, *blobs: bytes):
    return c.post(f"/api/projects/{pid}/uploads",
                  files=[("files", (f"p{i}.jpg", b, "image/jpeg")) for i, b in enumerate(blobs)])


def test_project_and_total_quotas_and_free_space(tmp_path):
    photo = _jpeg(0)
    with _client(tmp_path / "a", project_bytes=3 * len(photo)) as c:
        pid = c.post("/api/projects", json={"title": "q"}).json()["id"]
        assert _upload(c, pid, photo, _jpeg(1)).status_code == 200
        r = _upload(c, pid, _jpeg(2), _jpeg(3))
        assert r.status_code == 413 and "limit of" in r.json()["detail"] and "delete uploads" in r.json()["detail"]
        assert _stored(tmp_path / "a", pid) == (2, 2)
        other = c.post("/api/projects", json={"title": "other"}).json()["id"]  # per project: others may
        assert _upload(c, other, _jpeg(4)).status_code == 200
    with _client(tmp_path / "b", total_bytes=200_000) as c:  # the database alone takes some
        pid = c.post("/api/projects", json={"title": "t"}).json()["id"]
        r = _upload(c, pid, _jpeg(5, size=400))
        assert r.status_code == 503 and r.headers["retry-after"] and "--total-quota-gb" in r.json()["detail"]
        assert _stored(tmp_path / "b", pid) == (0, 0)
    free = shutil.disk_usage(tmp_path).free
    with _client(tmp_path / "c", min_free_bytes=free + (1 << 30)) as c:
        pid = c.post("/api/projects", json={"title": "f"}).json()["id"]
        r = _upload(c, pid, photo)
        assert r.status_code == 503 and "nearly full" in r.json()["detail"]
        assert _stored(tmp_path / "c", pid) == (0, 0)


def test_queue_length_and_upload_rate(tmp_path):
    with _client(tmp_path / "d", max_queued=2, uploads_per_minute=3) as c:
        pid = c.post("/api/projects", json={"title": "q"}).json()["id"]
        for i in range(3):
            assert _upload(c, pid, _jpeg(10 + i)).status_code == 200
        r = _upload(c, pid, _jpeg(20))
        assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1 and "a minute" in r.json()["detail"]
        assert _stored(tmp_path / "d", pid) == (3, 3)
        for _ in range(2):
            assert c.post(f"/api/projects/{pid}/jobs", json={"kind": "process"}).status_code == 200
        r = c.post(f"/api/projects/{pid}/jobs", json={"kind": "process"})
        assert r.status_code == 503 and "queue is full" in r.json()["detail"] and r.headers["retry-after"]
        assert len(c.get(f"/api/projects/{pid}/jobs").json()) == 2


@contextlib.contextmanager
def small_disk(path: Path, mb: int):
    """A real ``mb`` MB file system (tmpfs) at ``path``; skips where mounting is not allowed."""
    path.mkdir(parents=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={mb}m", "tmpfs", str(path)], capture_output=True,
                       text=True) if os.geteuid() == 0 and shutil.which("mount") else None
    if r is None or r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here (needs root): {r.stderr.strip() if r else 'not root'}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def test_a_full_disk_refuses_the_upload_keeps_nothing_and_recovers(tmp_path):
    with small_disk(tmp_path / "disk", 3) as disk, _client(disk / "data") as c:
        pid = c.post("/api/projects", json={"title": "full"}).json()["id"]
        big = _jpeg(30, size=256) + bytes(4 << 20)  # more than the disk holds: ENOSPC while streaming
        r = c.post(f"/api/projects/{pid}/uploads", files=[("files", ("big.jpg", big, "image/jpeg"))])
        assert r.status_code == 503 and "disk is full" in r.json()["detail"], r.text
        assert _stored(disk / "data", pid) == (0, 0)
        assert not list((disk / "data" / "projects" / pid / "uploads").glob(".staging-*"))
        assert _upload(c, pid, _jpeg(31)).status_code == 200  # the space came back: it works again
        with sqlite3.connect(disk / "data" / "heritage.db") as db:
            assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"


@pytest.mark.slow  # a real hnerf serve (~15 s); the in-process full-disk test above runs by default
def test_a_full_disk_over_real_http_answers_503_without_breaking_the_connection(tmp_path):
    """Regression (found by the reliability bench): on ENOSPC the upload answered before reading
    the rest of the body, so the client's connection could be reset instead of showing the
    message (the bench saw the reset; this test did not reproduce it before the fix, it checks the
    whole path over real HTTP)."""
    from server_helpers import Server

    with small_disk(tmp_path / "disk", 16) as disk:
        srv = Server(disk / "data", workers=0, extra=["--min-free-gb", "0"]).start()
        try:
            with srv.client() as c:
                pid = c.post("/api/projects", json={"title": "full"}).json()["id"]
                with open(disk / "filler", "wb") as f:  # the disk fills up (another program, say)
                    f.write(bytes(max(0, shutil.disk_usage(disk).free - (2 << 20))))
                big = [("files", (f"b{i}.jpg", _jpeg(40 + i, size=300) + bytes(256 << 10), "image/jpeg"))
                       for i in range(12)]
                r = c.post(f"/api/projects/{pid}/uploads", files=big)
                assert r.status_code == 503 and "disk is full" in r.json()["detail"]
                assert c.get("/api/health").status_code in (200, 503)  # the same connection still works
                assert c.get(f"/api/projects/{pid}/uploads").json()["files"] == []
        finally:
            srv.stop()
