"""Fixtures of the server tests: a shared platform, the lego scene zip, a private redis-server."""

from __future__ import annotations

import shutil
import subprocess
import time
import zipfile
from pathlib import Path

import pytest
from server_helpers import LEGO, Server, free_port


@pytest.fixture(scope="session")
def lego_zip(tmp_path_factory) -> Path:
    """The bundled lego sample as a posed-scene zip (a capture that needs no SfM)."""
    path = tmp_path_factory.mktemp("zips") / "lego.zip"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(LEGO.rglob("*")):
            if f.is_file():
                z.write(f, f"lego_100/{f.relative_to(LEGO)}")
    return path


@pytest.fixture(scope="session")
def platform(tmp_path_factory):
    """One server with one worker (SQLite queue) shared by the tests that do not restart it."""
    limits = ["--max-file-mb", "4", "--max-pixels", "3"]  # small, for the bad-input tests
    srv = Server(tmp_path_factory.mktemp("platform") / "data", extra=limits).start()
    yield srv
    srv.stop()


@pytest.fixture(scope="session")
def redis_url(tmp_path_factory):
    """A private redis-server on 127.0.0.1 (Debian's package; scripts/ci_server_deps.sh installs it)."""
    exe = shutil.which("redis-server")
    if exe is None:
        pytest.skip("redis-server not installed (apt-get install redis-server, or run scripts/ci_server_deps.sh)")
    port = free_port()
    d = tmp_path_factory.mktemp("redis")
    proc = subprocess.Popen([exe, "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no",
                             "--dir", str(d)], stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    import redis

    r = redis.Redis(port=port)
    for _ in range(100):
        try:
            r.ping()
            break
        except redis.ConnectionError:
            time.sleep(0.1)
    yield f"redis://127.0.0.1:{port}/0"
    proc.terminate()
    proc.wait(10)
