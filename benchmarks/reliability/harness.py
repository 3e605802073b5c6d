"""The platform as separate real processes: one ``hnerf serve --workers 0`` and ``hnerf worker``
processes the bench starts, kills with SIGKILL and starts again itself (no supervisor delay).

Quick test settings (as tests/server/server_helpers.py): heartbeat 0.5 s, lease 3 s, a checkpoint
every 2.4 s, one torch thread per process.
"""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "server"))

from server_helpers import LEGO, Server  # noqa: E402

QUICK = ["--heartbeat", "0.5", "--lease", "3", "--checkpoint-minutes", "0.04"]
TINY_PIPELINE = {"kind": "pipeline", "preset": "tiny", "steps": 300, "downscale": 2, "bake_views": 0,
                 "video_seconds": 0.5, "video_fps": 8, "video_size": 48}
"""A pipeline on the lego sample that runs in seconds (each stage still does its real work)."""


def lego_zip_bytes() -> bytes:
    """The bundled lego sample as a posed-scene zip (no SfM needed)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(LEGO.rglob("*")):
            if f.is_file():
                z.write(f, f"lego_100/{f.relative_to(LEGO)}")
    return buf.getvalue()


EDITOR, FUZZER, VIEWER = "bench-editor", "fuzz-editor", "bench-viewer"
"""The accounts of ``--accounts`` runs: the fault scenarios act as ``EDITOR`` (its API token),
schemathesis logs in as ``FUZZER`` (so its calls to ``/api/me/token`` cannot end the scenarios'
token), ``VIEWER`` owns nothing."""


def password(name: str) -> str:
    return f"{name}-password-0"


class Platform:
    """``hnerf serve`` (no workers of its own) plus ``n`` ``hnerf worker`` processes on ``data_dir``.

    With accounts on (``accounts=True``, or :attr:`accounts_default` for every platform a run
    starts) the server gets no ``--token``: the accounts are made with ``hnerf users`` before it
    starts, and :meth:`client` sends the editor's API token."""

    accounts_default = False
    """The reliability bench's ``--accounts`` sets this, so the platforms the fault scenarios start
    themselves (disk, Redis, load) run with accounts too."""

    def __init__(self, data_dir: Path, workers: int = 1, queue: str = "", token: str | None = None,
                 extra: list[str] | None = None, accounts: bool | None = None):
        self.data_dir, self.queue, self.n = Path(data_dir), queue, workers
        self.accounts = self.accounts_default if accounts is None else accounts
        self.server = Server(self.data_dir, workers=0, queue=queue, token=None if self.accounts else token,
                             extra=extra)
        self.workers: list[subprocess.Popen] = []
        self.log = self.data_dir.parent / f"workers-{self.data_dir.name}.log"

    def start(self) -> "Platform":
        self.data_dir.parent.mkdir(parents=True, exist_ok=True)
        if self.accounts and self.server.bearer is None:
            self.make_accounts()
        for _ in range(self.n):  # their start (importing torch) overlaps the server's
            self.start_worker()
        self.server.start()
        self.wait_workers(self.n)
        return self

    def client(self) -> httpx.Client:
        return self.server.client()

    def make_accounts(self) -> None:
        """:data:`EDITOR`, :data:`FUZZER` (editors) and :data:`VIEWER` through ``hnerf users``, as
        an operator makes them; the editor's API token becomes the client's credential."""
        def users(*args: str, stdin: str = "") -> str:
            cmd = [sys.executable, "-m", "heritage_nerf.cli.main", "users", "--data-dir", str(self.data_dir), *args]
            r = subprocess.run(cmd, input=stdin, capture_output=True, text=True, timeout=120)
            if r.returncode:
                raise RuntimeError(f"hnerf users {' '.join(args)}: {r.stdout}{r.stderr}")
            return r.stdout

        for name, role in ((EDITOR, "editor"), (FUZZER, "editor"), (VIEWER, "viewer")):
            users("add", name, "--role", role, "--password-stdin", stdin=password(name) + "\n")
        self.server.bearer = users("token", EDITOR).split()[-1]

    def login(self, name: str) -> str:
        """A session cookie of ``name`` from the login form (as a browser posts it)."""
        r = httpx.post(f"{self.server.url}/api/login", data={"name": name, "password": password(name)},
                       headers={"Origin": self.server.url}, timeout=60)
        if r.status_code != 303 or "hnerf_session" not in r.cookies:
            raise RuntimeError(f"login of {name}: {r.status_code} {r.text[:200]}")
        return r.cookies["hnerf_session"]

    def start_worker(self) -> subprocess.Popen:
        cmd = [sys.executable, "-m", "heritage_nerf.cli.main", "worker", "--data-dir", str(self.data_dir),
               "--threads", "1", *QUICK] + (["--queue", self.queue] if self.queue else [])
        env = {**os.environ, "OMP_NUM_THREADS": "1"}
        p = subprocess.Popen(cmd, stdout=open(self.log, "a"), stderr=subprocess.STDOUT, env=env,
                             start_new_session=True)
        self.workers.append(p)
        return p

    def wait_workers(self, n: int, timeout: float = 120) -> None:
        deadline = time.monotonic() + timeout
        with self.client() as c:
            while time.monotonic() < deadline:
                try:
                    if c.get("/api/health").json().get("workers", 0) >= n:
                        return
                except (httpx.HTTPError, ValueError):
                    pass
                time.sleep(0.2)
        raise RuntimeError(f"{n} workers did not come up: {self.log.read_text()[-2000:]}")

    def kill9_worker(self, i: int = 0) -> None:
        """SIGKILL worker ``i`` and start another in its place at once."""
        p = self.workers.pop(i)
        try:
            os.kill(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait()
        self.start_worker()

    def kill9_server(self) -> None:
        """SIGKILL the web process alone (the workers go on) and start it again on the same data dir."""
        os.kill(self.server.proc.pid, signal.SIGKILL)
        self.server.proc.wait()
        self.server.start()

    def stop(self) -> None:
        for p in self.workers:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.workers:
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        self.workers = []
        self.server.stop()
