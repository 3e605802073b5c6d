"""The load run: two workers train while locust's users work the server; the training's steps/s
against the same jobs with an idle server, in the same run (the machine's other load is shared
by both halves).

Each training job's speed is read from its ``job_progress`` events (steps over wall seconds,
between two moments the run notes), so the ratio compares like with like.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from reliability.faults import scene_project
from reliability.harness import Platform

HERE = Path(__file__).resolve().parent


@dataclass
class LoadResult:
    """Locust's per-endpoint figures and the training's speed with and without it."""

    users: int
    photos: int
    seconds: float
    endpoints: list[dict] = field(default_factory=list)
    requests: int = 0
    failures: int = 0
    idle_steps_s: float = 0.0
    loaded_steps_s: float = 0.0
    notes: list[str] = field(default_factory=list)


def _steps(c, jid: str) -> int:
    return int(c.get(f"/api/jobs/{jid}").json()["progress"].get("step") or 0)


def _rate(c, jids: list[str], seconds: float) -> float:
    """Summed steps/s of the jobs over ``seconds``."""
    s0, t0 = sum(_steps(c, j) for j in jids), time.monotonic()
    time.sleep(seconds)
    return (sum(_steps(c, j) for j in jids) - s0) / (time.monotonic() - t0)


def run_load(root: Path, users: int = 20, photos: int = 40, seconds: float = 90,
             idle_seconds: float = 45) -> LoadResult:
    """Idle steps/s, then ``seconds`` of locust with ``users`` users (figures in :class:`LoadResult`)."""
    res = LoadResult(users, photos, seconds)
    pf = Platform(root / "data", workers=2, extra=["--uploads-per-minute", "0", "--min-free-gb", "0"]).start()
    try:
        with pf.client() as c:
            pid = scene_project(c, "load training")
            body = {"kind": "train", "preset": "tiny", "steps": 10_000_000, "minutes": 600, "downscale": 2}
            jids = [c.post(f"/api/projects/{pid}/jobs", json=body).json()["id"] for _ in range(2)]
            deadline = time.monotonic() + 180
            while time.monotonic() < deadline and min(_steps(c, j) for j in jids) < 20:
                time.sleep(1)
            res.idle_steps_s = _rate(c, jids, idle_seconds)
            env = {**os.environ, "HNERF_PHOTOS": str(photos), "HNERF_JOB": jids[0],
                   "HNERF_TOKEN": pf.server.bearer or ""}  # accounts on: the editor's API token
            prefix = root / "locust"
            cmd = [str(Path(sys.executable).with_name("locust")), "-f", str(HERE / "locustfile.py"), "--headless",
                   "-u", str(users), "-r", str(users), "-t", f"{int(seconds)}s", "--host", pf.server.url,
                   "--csv", str(prefix), "--only-summary", "--stop-timeout", "10"]
            proc = subprocess.Popen(cmd, stdout=open(root / "locust.log", "w"), stderr=subprocess.STDOUT, env=env)
            time.sleep(min(20, seconds / 4))  # past the ramp-up (the uploads come first)
            res.loaded_steps_s = _rate(c, jids, max(10, seconds - min(20, seconds / 4) - 10))
            proc.wait(timeout=seconds + 120)
            for j in jids:
                c.post(f"/api/jobs/{j}/cancel")
        with open(f"{prefix}_stats.csv") as f:
            for row in csv.DictReader(f):
                if row["Name"] == "Aggregated":
                    res.requests, res.failures = int(row["Request Count"]), int(row["Failure Count"])
                    continue
                res.endpoints.append({"name": row["Name"], "n": int(row["Request Count"]),
                                      "fail": int(row["Failure Count"]), "p50": float(row["50%"] or 0),
                                      "p99": float(row["99%"] or 0)})
        fails = Path(f"{prefix}_failures.csv")
        if fails.exists():
            res.notes += [", ".join(r.values())[:200] for r in csv.DictReader(open(fails))][:5]
    finally:
        pf.stop()
    return res
