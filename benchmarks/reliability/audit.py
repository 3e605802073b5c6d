"""After each fault: what held and what was lost.

- every job the bench created exists once and ended ``done`` or ``failed`` with a reason (none
  left ``queued`` / ``running``: stuck; none missing: silently lost);
- no job ended twice (its ``state`` events: a job finishes once), no artifact is recorded twice;
- every stored upload is whole: its file exists with the recorded size and the checksum of what
  the client sent; every artifact's file exists;
- ``PRAGMA integrity_check`` of the database says ``ok``; the server still answers.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx


@dataclass
class Audit:
    """What one check found; ``lost`` counts jobs stuck, missing or duplicated and files broken."""

    jobs: int = 0
    done: int = 0
    failed: int = 0
    lost: int = 0
    problems: list[str] = field(default_factory=list)

    def bad(self, what: str) -> None:
        self.lost += 1
        self.problems.append(what)


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def wait_settled(client: httpx.Client, job_ids: list[str], timeout: float) -> None:
    """Until every job is done, failed or cancelled (or the time is up: the rest count as stuck)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            states = [client.get(f"/api/jobs/{j}").json().get("state") for j in job_ids]
        except (httpx.HTTPError, ValueError):
            states = [None]
        if all(s in ("done", "failed", "cancelled") for s in states):
            return
        time.sleep(0.5)


def audit(data_dir: Path, client: httpx.Client, job_ids: list[str], sent: dict[str, str] | None = None,
          expect_failed: set[str] | None = None) -> Audit:
    """Check the platform on ``data_dir`` after a fault (see the module docstring). ``sent``:
    ``{upload name: sha256 of the bytes sent}`` of the uploads the server said it stored."""
    a = Audit()
    why = ""
    try:  # answering is a 200, or a 503 that says why (a full disk)
        r = client.get("/api/health")
        why = f"{r.status_code} {r.text[:120]}"
        ok = r.json().get("ok") is True or (r.status_code == 503 and bool(r.json().get("detail")))
    except (httpx.HTTPError, ValueError) as e:
        ok, why = False, why or f"{type(e).__name__}: {e}"
    if not ok:
        a.bad(f"the server does not answer ({why})")
    db = sqlite3.connect(data_dir / "heritage.db")
    db.row_factory = sqlite3.Row
    try:
        if (r := db.execute("PRAGMA integrity_check").fetchone()[0]) != "ok":
            a.bad(f"integrity_check: {r}")
        for jid in job_ids:
            rows = db.execute("SELECT * FROM jobs WHERE id = ?", (jid,)).fetchall()
            if len(rows) != 1:
                a.bad(f"job {jid}: {len(rows)} rows")
                continue
            a.jobs += 1
            job = rows[0]
            if job["state"] == "done":
                a.done += 1
            elif job["state"] == "failed" and (job["error"] or "").strip():
                a.failed += 1
                if expect_failed is None or jid not in expect_failed:
                    a.problems.append(f"job {jid} failed: {job['error'][:200]}")
            else:
                a.bad(f"job {jid} left {job['state']} (stuck) error={job['error']!r}")
            events = data_dir / "jobs" / jid / "events.jsonl"
            if events.exists():
                parsed, torn = [], 0
                for line in events.read_bytes().splitlines():
                    try:
                        parsed.append(json.loads(line))
                    except ValueError:
                        torn += 1
                if torn:  # the channel takes back a write the disk cut short: none may be left
                    a.bad(f"job {jid}: {torn} torn lines in events.jsonl")
                ends = [e for e in parsed
                        if e.get("type") == "state" and e.get("state") in ("done", "failed")]
                if len(ends) > 1 and not all(e.get("state") == "failed" for e in ends[:-1]):
                    a.bad(f"job {jid}: ended {len(ends)} times: {[e['state'] for e in ends]}")
        dup = db.execute("SELECT job_id, name, COUNT(*) AS n FROM artifacts GROUP BY job_id, name HAVING n > 1")
        for r in dup.fetchall():
            a.bad(f"artifact {r['name']} of job {r['job_id']} recorded {r['n']} times")
        for r in db.execute("SELECT * FROM artifacts").fetchall():
            if not (data_dir / r["path"]).exists():
                a.bad(f"artifact {r['name']} of job {r['job_id']}: {r['path']} is missing")
        for r in db.execute("SELECT * FROM uploads").fetchall():
            p = data_dir / r["path"]
            if not p.exists():
                a.bad(f"upload {r['name']}: file missing")
            elif p.is_file():
                data = p.read_bytes()
                if len(data) != r["bytes"]:
                    a.bad(f"upload {r['name']}: {len(data)} bytes stored, {r['bytes']} recorded")
                elif sent and r["name"] in sent and sha256(data) != sent[r["name"]]:
                    a.bad(f"upload {r['name']}: checksum differs from what was sent")
    finally:
        db.close()
    leftovers = list((data_dir / "projects").glob("*/uploads/.staging-*")) if (data_dir / "projects").exists() else []
    if leftovers and ok:
        a.problems.append(f"{len(leftovers)} staging folders left (removed at the next start)")
    return a
