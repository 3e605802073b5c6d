"""Fault scenarios on real processes. Each returns :class:`Tried` rows: what was done, how many
times, and the audit after it (benchmarks/reliability/audit.py).

- kill -9 of a worker at a random moment of each stage of a job (process, train, bake, evaluate,
  render): a new worker takes the job once its lease is stale; it resumes where it stopped;
- kill -9 of the web process during an upload (the cut upload leaves nothing) and during a job
  (the workers go on; the new web process sees their work);
- the data dir's disk filling up (a real small tmpfs) during an upload and during a checkpoint;
- Redis restarted under a running job (Redis queue);
- a truncated checkpoint and a truncated asset file.
"""

from __future__ import annotations

import contextlib
import io
import os
import random
import shutil
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import numpy as np
from PIL import Image

from reliability.audit import Audit, audit, sha256, wait_settled
from reliability.harness import TINY_PIPELINE, Platform, lego_zip_bytes

STAGES = ("process", "train", "bake", "evaluate", "render")


@dataclass
class Tried:
    """One kind of fault: how many times it was done and what the audits after it found."""

    what: str
    times: int = 0
    jobs: int = 0
    done: int = 0
    failed_clearly: int = 0
    lost: int = 0
    notes: list[str] = field(default_factory=list)

    def add(self, a: Audit, times: int = 1) -> None:
        self.times += times
        self.jobs += a.jobs
        self.done += a.done
        self.failed_clearly += a.failed
        self.lost += a.lost
        self.notes += a.problems


def photo(seed: int, size: int = 64) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(np.random.default_rng(seed).integers(0, 255, (size, size, 3), dtype=np.uint8)).save(
        buf, "JPEG", quality=92)
    return buf.getvalue()


def lego_project(c: httpx.Client, title: str) -> str:
    pid = c.post("/api/projects", json={"title": title}).json()["id"]
    r = c.post(f"/api/projects/{pid}/uploads", files=[("files", ("lego.zip", lego_zip_bytes(), "application/zip"))])
    r.raise_for_status()
    return pid


def stage_of(c: httpx.Client, jid: str) -> tuple[str, str]:
    job = c.get(f"/api/jobs/{jid}").json()
    return job["state"], str(job["progress"].get("stage", "")).split(":")[0]


def wait_stage(c: httpx.Client, jid: str, stage: str, timeout: float = 240) -> bool:
    """Until job ``jid`` runs ``stage``; False when it went past it (or ended) first."""
    order = {s: i for i, s in enumerate(STAGES)}
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        state, now = stage_of(c, jid)
        if state == "running" and now == stage:
            return True
        if state in ("done", "failed", "cancelled") or order.get(now, -1) > order[stage]:
            return False
        time.sleep(0.05)
    return False


def wait_claimed(c: httpx.Client, jid: str, attempts: int, timeout: float = 120) -> None:
    """Until a worker has claimed job ``jid`` more than ``attempts`` times (or it ended)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = c.get(f"/api/jobs/{jid}").json()
        if job["attempts"] > attempts or job["state"] in ("done", "failed", "cancelled"):
            return
        time.sleep(0.1)


def kill_workers_in_stages(pf: Platform, rng: random.Random, stages=STAGES, job: dict | None = None,
                           settle: float | None = 400, pid: str | None = None) -> tuple[Tried, list[str]]:
    """One job; in each of ``stages`` (a stage may come twice), at a random moment, kill -9 the
    worker running it (a new one starts at once). ``settle`` None: return without waiting for the
    job to end nor auditing it (the caller does)."""
    t = Tried("kill -9 worker (" + ", ".join(dict.fromkeys(stages)) + ")")
    missed = []
    with pf.client() as c:
        pid = pid or lego_project(c, "kill worker")
        jid = c.post(f"/api/projects/{pid}/jobs", json=job or TINY_PIPELINE).json()["id"]
        ids = [jid]
        for s in stages:
            target = jid
            if s == "render" and (job or TINY_PIPELINE)["kind"] == "pipeline":
                target = _video_job(c, jid)  # a pipeline's video is a render job of its own
                if target is None:
                    missed.append(s)
                    continue
                ids.append(target)
            if not wait_stage(c, target, s):
                missed.append(s)
                continue
            attempts = c.get(f"/api/jobs/{target}").json()["attempts"]
            time.sleep(rng.uniform(0.0, 1.5 if s in ("train", "bake") else 0.3))
            pf.kill9_worker(0)
            t.times += 1
            wait_claimed(c, target, attempts)  # the next kill hits the worker that took the job over
        if missed:
            t.notes.append(f"stages over before a kill: {missed}")
        ids = list(dict.fromkeys(ids))
        if settle is None:
            return t, ids
        wait_settled(c, ids, settle)
        t.add(audit(pf.data_dir, c, ids), times=0)
    return t, ids


def _video_job(c: httpx.Client, jid: str, timeout: float = 400) -> str | None:
    """The render job a pipeline queues for its video once it is done (None: it ended otherwise)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = c.get(f"/api/jobs/{jid}").json()
        if job["state"] in ("done", "failed", "cancelled"):
            return (job.get("result") or {}).get("video_job")
        time.sleep(0.05)
    return None


def kill_server_during_upload(pf: Platform, rng: random.Random, photos: int = 30) -> Tried:
    """An upload streamed slowly; kill -9 the web process in the middle; start it again; the cut
    upload left nothing; the same upload sent again is stored whole (checksums)."""
    t = Tried("kill -9 server during an upload")
    blobs = {f"p{i:03d}.jpg": photo(1000 + i) for i in range(photos)}
    boundary = "hnerfbenchboundary"

    def body():
        for name, data in blobs.items():
            yield (f"--{boundary}\r\nContent-Disposition: form-data; name=\"files\"; filename=\"{name}\"\r\n"
                   "Content-Type: image/jpeg\r\n\r\n").encode() + data + b"\r\n"
            time.sleep(0.05)
        yield f"--{boundary}--\r\n".encode()

    with pf.client() as c:
        pid = c.post("/api/projects", json={"title": "cut upload"}).json()["id"]
    result: dict = {}

    def send():
        try:
            with pf.client() as c2:
                result["r"] = c2.post(f"/api/projects/{pid}/uploads", content=body(),
                                      headers={"Content-Type": f"multipart/form-data; boundary={boundary}"})
        except httpx.HTTPError as e:
            result["e"] = e

    th = threading.Thread(target=send)
    th.start()
    time.sleep(rng.uniform(0.2, 0.05 * photos * 0.8))
    pf.kill9_server()
    th.join(60)
    t.times += 1
    with pf.client() as c:
        stored = c.get(f"/api/projects/{pid}/uploads").json()["files"]
        a = audit(pf.data_dir, c, [])
        if "r" in result and result["r"].status_code == 200:
            t.notes.append("the upload finished before the kill")
        elif stored:
            a.bad(f"a cut upload left {len(stored)} files stored")
        r = c.post(f"/api/projects/{pid}/uploads", files=[("files", (n, b, "image/jpeg")) for n, b in blobs.items()])
        if r.status_code != 200:
            a.bad(f"the upload sent again was refused: {r.status_code} {r.text[:200]}")
        a2 = audit(pf.data_dir, c, [], sent={n: sha256(b) for n, b in blobs.items()})
    a.lost += a2.lost
    a.problems += a2.problems
    t.add(a, times=0)
    return t


def kill_server_during_job(pf: Platform, rng: random.Random, stage: str = "train") -> tuple[Tried, list[str]]:
    """kill -9 of the web process while a worker runs ``stage``: the job goes on and ends."""
    t = Tried(f"kill -9 server during {stage}")
    with pf.client() as c:
        pid = lego_project(c, "kill server")
        jid = c.post(f"/api/projects/{pid}/jobs", json=TINY_PIPELINE).json()["id"]
        hit = wait_stage(c, jid, stage)
    if hit:
        time.sleep(rng.uniform(0.0, 1.0))
        pf.kill9_server()
        t.times += 1
    with pf.client() as c:
        wait_settled(c, [jid], 400)
        t.add(audit(pf.data_dir, c, [jid]), times=0)
    return t, [jid]


# ------------------------------------------------------------------------------ disk full
@contextlib.contextmanager
def small_disk(path: Path, mb: int):
    """A real ``mb`` MB tmpfs at ``path`` (root only); yields None where it cannot be mounted."""
    path.mkdir(parents=True, exist_ok=True)
    ok = False
    if os.geteuid() == 0 and shutil.which("mount"):
        ok = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={mb}m", "tmpfs", str(path)],
                            capture_output=True).returncode == 0
    try:
        yield path if ok else None
    finally:
        if ok:
            subprocess.run(["umount", "-l", str(path)], capture_output=True)


def fill(path: Path, keep: int = 0) -> Path:
    """A file that takes all the free space of ``path``'s file system but ``keep`` bytes."""
    f = path / "filler.bin"
    with open(f, "wb") as out:
        chunk = bytes(1 << 20)
        try:
            while shutil.disk_usage(path).free > keep + len(chunk):
                out.write(chunk)
                out.flush()
            out.write(bytes(max(0, shutil.disk_usage(path).free - keep)))
            out.flush()
        except OSError:
            pass
    return f


def disk_full(root: Path, rng: random.Random) -> list[Tried]:
    """The data dir on a 48 MB tmpfs: an upload bigger than the free space, then a training job
    whose checkpoint finds the disk full; after freeing the space the job resumes and ends."""
    up, ck = Tried("disk full during upload"), Tried("disk full during a checkpoint")
    with small_disk(root / "disk", 48) as disk:
        if disk is None:
            up.notes.append("skipped: cannot mount a tmpfs here (needs root)")
            ck.notes.append("skipped: cannot mount a tmpfs here (needs root)")
            return [up, ck]
        pf = Platform(disk / "data", workers=1, extra=["--min-free-gb", "0"]).start()
        try:
            with pf.client() as c:
                pid = scene_project(c, "disk")
                filler = fill(disk, keep=2 << 20)
                blobs = {f"d{i}.jpg": photo(2000 + i, size=300) + bytes(256 << 10) for i in range(12)}
                r = c.post(f"/api/projects/{pid}/uploads", files=[("files", (n, b, "image/jpeg"))
                                                                   for n, b in blobs.items()])
                up.times += 1
                a = audit(pf.data_dir, c, [])
                if r.status_code != 503 or "disk is full" not in r.json().get("detail", ""):
                    a.bad(f"upload on a full disk: {r.status_code} {r.text[:200]}")
                if len(c.get(f"/api/projects/{pid}/uploads").json()["files"]) != 1:
                    a.bad("files of the refused upload were stored")
                up.add(a, times=0)
                filler.unlink()

                jid = c.post(f"/api/projects/{pid}/jobs", json={"kind": "train", "preset": "tiny", "steps": 400,
                                                               "downscale": 4}).json()["id"]
                wait_stage(c, jid, "train")
                time.sleep(rng.uniform(1.0, 3.0))
                filler = fill(disk, keep=0)
                ck.times += 1
                wait_settled(c, [jid], 90)
                try:
                    r = c.get(f"/api/jobs/{jid}")
                    job = r.json() if r.status_code == 200 else {"state": f"answer {r.status_code}",
                                                                 "error": r.json().get("detail", "")}
                except (httpx.HTTPError, ValueError) as e:  # the server itself on a full disk
                    job = {"state": f"no answer ({type(e).__name__})", "error": ""}
                filler.unlink()  # the audit needs space too (SQLite's shared-memory file)
                wait_settled(c, [jid], 120)  # what was written while the disk was full is sorted out now
                a = audit(pf.data_dir, c, [jid], expect_failed={jid})
                if job["state"] == "failed" and "disk is full" not in (job["error"] or ""):
                    a.bad(f"the job failed without saying the disk is full: {job['error']}")
                if c.get(f"/api/jobs/{jid}").json()["state"] == "failed":  # resumed with space: continues, ends
                    c.post(f"/api/jobs/{jid}/resume")
                wait_settled(c, [jid], 240)
                a2 = audit(pf.data_dir, c, [jid])
                if c.get(f"/api/jobs/{jid}").json()["state"] != "done":
                    a2.bad("the job did not end done after the space came back")
                a.lost += a2.lost
                a.problems += a2.problems
                ck.notes.append(f"with the disk full: {job['state']} ({(job['error'] or '')[:80]})")
                ck.add(a, times=0)
        finally:
            pf.stop()
    return [up, ck]


def scene_project(c: httpx.Client, title: str, timeout: float = 120) -> str:
    """A project whose scene is processed (the lego zip through a process job): train jobs can run."""
    pid = lego_project(c, title)
    jid = c.post(f"/api/projects/{pid}/jobs", json={"kind": "process"}).json()["id"]
    wait_settled(c, [jid], timeout)
    return pid


def redis_restart(root: Path, rng: random.Random) -> Tried:
    """The Redis queue: a job running and one waiting when redis-server is killed and started
    again (empty: no persistence); both must end."""
    import redis as redis_lib

    t = Tried("Redis restarted under a running job")
    exe = shutil.which("redis-server")
    if exe is None:
        t.notes.append("skipped: redis-server not installed (scripts/ci_server_deps.sh)")
        return t
    from server_helpers import free_port

    port = free_port()
    rdir = root / "redis"
    rdir.mkdir(parents=True, exist_ok=True)

    def start():
        p = subprocess.Popen([exe, "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no",
                              "--dir", str(rdir)], stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
        r = redis_lib.Redis(port=port)
        for _ in range(100):
            try:
                r.ping()
                break
            except redis_lib.ConnectionError:
                time.sleep(0.1)
        return p

    proc = start()
    pf = Platform(root / "rdata", workers=1, queue=f"redis://127.0.0.1:{port}/0",
                  extra=["--min-free-gb", "0"]).start()
    try:
        with pf.client() as c:
            pid = scene_project(c, "redis")
            body = {"kind": "train", "preset": "tiny", "steps": 200, "downscale": 4}
            jids = [c.post(f"/api/projects/{pid}/jobs", json=body).json()["id"] for _ in range(2)]
            wait_stage(c, jids[0], "train")
            time.sleep(rng.uniform(0.5, 2.0))
            proc.kill()
            proc.wait()
            time.sleep(rng.uniform(0.5, 2.0))
            proc = start()
            t.times += 1
            wait_settled(c, jids, 300)
            t.add(audit(pf.data_dir, c, jids), times=0)
    finally:
        pf.stop()
        proc.kill()
        proc.wait()
    return t


def corrupt_files(pf: Platform, rng: random.Random) -> list[Tried]:
    """An asset page truncated, then rendered; a checkpoint truncated while its job is paused,
    then resumed: each job ends done or failed with a reason, the server keeps answering."""
    ck, asset = Tried("truncated checkpoint, then resume"), Tried("truncated asset file, then render")
    with pf.client() as c:
        pid = scene_project(c, "corrupt")
        train = {"kind": "train", "preset": "tiny", "steps": 150, "downscale": 4}
        first = c.post(f"/api/projects/{pid}/jobs", json=train).json()["id"]
        wait_settled(c, [first], 240)
        bake = c.post(f"/api/projects/{pid}/jobs", json={"kind": "bake", "bake_views": 0}).json()
        if "id" in bake:
            wait_settled(c, [bake["id"]], 300)
            pages = sorted((pf.data_dir / "jobs" / bake["id"]).rglob("*.png"))
            if pages:
                victim = pages[rng.randrange(len(pages))]
                victim.write_bytes(victim.read_bytes()[:40])
            r = c.post(f"/api/projects/{pid}/jobs", json={"kind": "render", "video_seconds": 0.5, "video_fps": 4,
                                                         "video_size": 32}).json()
            asset.times += 1
            if "id" in r:
                wait_settled(c, [r["id"]], 240)
                asset.add(audit(pf.data_dir, c, [r["id"]], expect_failed={r["id"]}), times=0)
                job = c.get(f"/api/jobs/{r['id']}").json()
                asset.notes.append(f"ended {job['state']}" + (f": {job['error'][:100]}" if job["error"] else ""))
            else:
                asset.notes.append(f"render refused: {str(r)[:100]}")

        jid = c.post(f"/api/projects/{pid}/jobs", json={**train, "steps": 400}).json()["id"]
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and not list((pf.data_dir / "jobs" / jid).rglob("*.pt")):
            time.sleep(0.3)
        c.post(f"/api/jobs/{jid}/pause")
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and c.get(f"/api/jobs/{jid}").json()["state"] not in ("paused", "done"):
            time.sleep(0.3)
        for p in (pf.data_dir / "jobs" / jid).rglob("*.pt"):
            data = p.read_bytes()
            p.write_bytes(data[: rng.randrange(1, max(2, len(data) // 2))])
        c.post(f"/api/jobs/{jid}/resume")
        ck.times += 1
        wait_settled(c, [jid], 240)
        ck.add(audit(pf.data_dir, c, [jid], expect_failed={jid}), times=0)
        job = c.get(f"/api/jobs/{jid}").json()
        ck.notes.append(f"ended {job['state']}" + (f": {job['error'][:100]}" if job["error"] else ""))
    return [ck, asset]
