"""Real platform processes for the server tests: ``hnerf serve`` (+ workers), HTTP helpers.

Nothing is mocked: the tests talk HTTP / WebSocket to a server started as a subprocess, whose
workers run real jobs through the SQLite or Redis queue. Short heartbeats, leases and checkpoint
intervals keep the restart test quick; one torch thread per worker keeps the shared CPU usable.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[2]
LEGO = REPO / "samples" / "lego_100"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def static_site(folder: Path):
    """``python -m http.server`` serving ``folder`` on a free loopback port (an exported site with
    no hnerf behind it); yields its base URL once it answers, stops it on exit."""
    port = free_port()
    http = subprocess.Popen([sys.executable, "-m", "http.server", str(port), "--bind", "127.0.0.1"], cwd=folder,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(100):
            try:
                httpx.get(f"{url}/", timeout=1)
                break
            except httpx.HTTPError:
                time.sleep(0.1)
        yield url
    finally:
        http.terminate()
        http.wait(10)


def children(pid: int) -> list[int]:
    """Direct child processes of ``pid`` (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


class Server:
    """One ``hnerf serve`` subprocess on a free port."""

    def __init__(self, data_dir: Path, workers: int = 1, queue: str = "", token: str | None = None,
                 host: str = "127.0.0.1", extra: list[str] | None = None, defaults: bool = False):
        """``defaults``: run as a user would (``hnerf serve`` with torch's threads, the default
        heartbeat, lease and checkpoint interval) instead of the quick test settings."""
        self.data_dir, self.workers, self.queue, self.token, self.host = data_dir, workers, queue, token, host
        self.defaults = defaults
        self.extra = extra or []
        self.proc = None
        self.bearer: str | None = None
        """An account's API token the client sends when the server has no ``--token`` (accounts on)."""
        self.log = data_dir.parent / f"serve-{data_dir.name}.log"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> "Server":
        self.port = free_port()
        cmd = [sys.executable, "-m", "heritage_nerf.cli.main", "serve", "--data-dir", str(self.data_dir),
               "--host", self.host, "--port", str(self.port), "--workers", str(self.workers), *self.extra]
        if not self.defaults:
            cmd += ["--threads", "1", "--heartbeat", "0.5", "--lease", "3", "--checkpoint-minutes", "0.04"]
        if self.queue:
            cmd += ["--queue", self.queue]
        if self.token:
            cmd += ["--token", self.token]
        env = dict(os.environ) if self.defaults else {**os.environ, "OMP_NUM_THREADS": "1"}
        self.proc = subprocess.Popen(cmd, stdout=open(self.log, "a"), stderr=subprocess.STDOUT, env=env)
        deadline = time.monotonic() + 180  # a loaded shared machine at nice 19 imports torch slowly
        while time.monotonic() < deadline:
            if self.token is None and "access token: " in self.log.read_text():
                self.token = self.log.read_text().split("access token: ")[-1].split()[0]
            try:
                h = self.client().get("/api/health").json()
                if h.get("workers", 0) >= self.workers and (self.token or self.host == "127.0.0.1"):
                    return self
            except (httpx.HTTPError, ValueError):
                pass
            if self.proc.poll() is not None:
                raise RuntimeError(f"hnerf serve exited: {self.log.read_text()[-3000:]}")
            time.sleep(0.3)
        self.stop()  # never leave a half-started server (and its workers) behind on a shared machine
        raise RuntimeError(f"hnerf serve did not come up: {self.log.read_text()[-3000:]}")

    def client(self) -> httpx.Client:
        bearer = self.token or self.bearer
        headers = {"Authorization": f"Bearer {bearer}"} if bearer else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=60)

    def kill9(self) -> None:
        """SIGKILL the server and its workers at once (a power cut, as far as they can tell)."""
        pids = [self.proc.pid, *children(self.proc.pid)]
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.proc.wait()

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        kids = children(self.proc.pid)
        self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(40)
        except subprocess.TimeoutExpired:
            self.kill9()
        for pid in kids:  # none should be left; never leave one behind on a shared machine
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def wait_job(client: httpx.Client, jid: str, states=("done", "failed", "cancelled"), timeout: float = 300) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = client.get(f"/api/jobs/{jid}").json()
        if job["state"] in states:
            return job
        time.sleep(0.5)
    raise AssertionError(f"job {jid} still {job['state']} after {timeout} s: {job}")


def make_project(client: httpx.Client, title: str = "test") -> str:
    r = client.post("/api/projects", json={"title": title, "place": "test bench", "licence": "CC-BY-4.0"})
    assert r.status_code == 200, r.text
    return r.json()["id"]


def lego_scene_project(client: httpx.Client, lego_zip: Path, title: str = "lego") -> str:
    """A project whose scene is processed (the lego zip), ready for train jobs."""
    pid = make_project(client, title)
    with open(lego_zip, "rb") as f:
        r = client.post(f"/api/projects/{pid}/uploads", files=[("files", ("lego.zip", f, "application/zip"))])
    assert r.status_code == 200, r.text
    job = client.post(f"/api/projects/{pid}/jobs", json={"kind": "process"}).json()
    assert wait_job(client, job["id"], timeout=120)["state"] == "done"
    return pid
