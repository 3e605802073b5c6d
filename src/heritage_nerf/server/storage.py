"""All database work of the platform: projects, uploads, jobs (with leases), artifacts, annotations.

Plain :mod:`sqlite3` from the standard library, not an ORM: six small tables, every query in this
module, and the job lease logic needs exact control of transactions (``BEGIN IMMEDIATE`` + one
conditional ``UPDATE`` is the whole claim protocol). The schema has a version
(``schema_version``) and a list of forward migrations, applied in order at start; a database from
a newer hnerf is refused rather than guessed at.

Every call opens its own short-lived connection, so the web process's threads and any number of
worker processes (on other machines too, over a shared data dir) can use one ``Store``. Rows come
back as plain dicts with JSON columns decoded.
"""

from __future__ import annotations

import json
import secrets
import sqlite3
import time
from contextlib import contextmanager
from pathlib import Path

DB_NAME = "heritage.db"

# Forward migrations: MIGRATIONS[i] takes the schema from version i to i + 1. Never edit one that
# has shipped; append a new one.
MIGRATIONS: list[str] = [
    """
    CREATE TABLE projects (id TEXT PRIMARY KEY, meta TEXT NOT NULL, created REAL NOT NULL, updated REAL NOT NULL);
    CREATE TABLE uploads (id TEXT PRIMARY KEY, project_id TEXT NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
        kind TEXT NOT NULL, name TEXT NOT NULL, path TEXT NOT NULL, bytes INTEGER NOT NULL,
        info TEXT NOT NULL, created REAL NOT NULL);
    CREATE TABLE jobs (id TEXT PRIMARY KEY, project_id TEXT NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
        kind TEXT NOT NULL, params TEXT NOT NULL, queue TEXT NOT NULL, state TEXT NOT NULL,
        progress TEXT NOT NULL, result TEXT NOT NULL, error TEXT, lease TEXT, heartbeat REAL,
        attempts INTEGER NOT NULL DEFAULT 0, cancel INTEGER NOT NULL DEFAULT 0,
        created REAL NOT NULL, started REAL, finished REAL);
    CREATE INDEX jobs_state ON jobs(state);
    CREATE TABLE artifacts (id TEXT PRIMARY KEY, project_id TEXT NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
        job_id TEXT NOT NULL, name TEXT NOT NULL, path TEXT NOT NULL, created REAL NOT NULL);
    CREATE TABLE annotations (id TEXT PRIMARY KEY, project_id TEXT NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
        body TEXT NOT NULL, created REAL NOT NULL, updated REAL NOT NULL);
    CREATE TABLE workers (id TEXT PRIMARY KEY, info TEXT NOT NULL, seen REAL NOT NULL);
    """,
    # 2: pause (a running job's worker stops it with a checkpoint; state 'paused' until resumed)
    """
    ALTER TABLE jobs ADD COLUMN pause INTEGER NOT NULL DEFAULT 0;
    """,
]
SCHEMA_VERSION = len(MIGRATIONS)

JOB_STATES = ("queued", "running", "paused", "done", "failed", "cancelled")
RESUMABLE = ("paused", "cancelled", "failed")
"""States a job can be resumed (re-queued) from: its finished stages are kept, training continues
from its checkpoint."""
_JSON_COLS = {"meta", "info", "params", "progress", "result", "body"}


class StoreError(RuntimeError):
    """The database cannot be used (e.g. written by a newer hnerf); the message says what to do."""


def new_id() -> str:
    """A fresh id: 16 hex digits (also the name of the object's folder)."""
    return secrets.token_hex(8)


def _row(cur: sqlite3.Cursor, r: tuple) -> dict:
    d = {c[0]: v for c, v in zip(cur.description, r)}
    for k in _JSON_COLS & d.keys():
        d[k] = json.loads(d[k]) if d[k] is not None else None
    return d


class Store:
    """The platform database at ``data_dir/heritage.db``.

    Args:
        data_dir: the data directory (created if missing).
        wal: write-ahead logging (fast, one machine only); False for a data dir on a network
            filesystem shared by several machines (WAL needs shared memory, so it breaks there).
    """

    def __init__(self, data_dir: str | Path, wal: bool = True):
        self.data_dir = Path(data_dir)
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.data_dir / DB_NAME
        with self._conn() as c:
            c.execute("PRAGMA journal_mode=" + ("WAL" if wal else "DELETE"))
        self.migrate()

    @contextmanager
    def _conn(self):
        c = sqlite3.connect(self.path, timeout=60, isolation_level=None)
        c.row_factory = _row
        c.execute("PRAGMA foreign_keys=ON")
        c.execute("PRAGMA busy_timeout=60000")
        try:
            yield c
        finally:
            c.close()

    @contextmanager
    def tx(self):
        """A write transaction (``BEGIN IMMEDIATE``: takes the write lock up front, so two
        claimers never both read 'queued')."""
        with self._conn() as c:
            c.execute("BEGIN IMMEDIATE")
            try:
                yield c
            except BaseException:
                c.execute("ROLLBACK")
                raise
            c.execute("COMMIT")

    def migrate(self) -> int:
        """Apply the forward migrations the database lacks; returns the schema version."""
        with self.tx() as c:
            c.execute("CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL)")
            row = c.execute("SELECT version FROM schema_version").fetchone()
            version = row["version"] if row else 0
            if row is None:
                c.execute("INSERT INTO schema_version VALUES (0)")
            if version > SCHEMA_VERSION:
                raise StoreError(f"{self.path} has schema version {version}; this hnerf knows up to "
                                 f"{SCHEMA_VERSION}: upgrade hnerf or use another --data-dir")
            for v in range(version, SCHEMA_VERSION):
                for stmt in filter(str.strip, MIGRATIONS[v].split(";")):
                    c.execute(stmt)
            c.execute("UPDATE schema_version SET version = ?", (SCHEMA_VERSION,))
        return SCHEMA_VERSION

    def _one(self, sql: str, args=()) -> dict | None:
        with self._conn() as c:
            return c.execute(sql, args).fetchone()

    def _all(self, sql: str, args=()) -> list[dict]:
        with self._conn() as c:
            return c.execute(sql, args).fetchall()

    # ------------------------------------------------------------------ projects
    def create_project(self, meta: dict) -> dict:
        pid, now = new_id(), time.time()
        with self.tx() as c:
            c.execute("INSERT INTO projects VALUES (?, ?, ?, ?)", (pid, json.dumps(meta), now, now))
        return self.project(pid)

    def project(self, pid: str) -> dict | None:
        return self._one("SELECT * FROM projects WHERE id = ?", (pid,))

    def projects(self) -> list[dict]:
        return self._all("SELECT * FROM projects ORDER BY created")

    def update_project(self, pid: str, meta: dict) -> dict | None:
        with self.tx() as c:
            c.execute("UPDATE projects SET meta = ?, updated = ? WHERE id = ?", (json.dumps(meta), time.time(), pid))
        return self.project(pid)

    def delete_project(self, pid: str) -> bool:
        with self.tx() as c:
            return c.execute("DELETE FROM projects WHERE id = ?", (pid,)).rowcount > 0

    # ------------------------------------------------------------------ uploads
    def add_uploads(self, pid: str, rows: list[dict]) -> list[dict]:
        """Insert several uploads in one transaction (all or none)."""
        now = time.time()
        with self.tx() as c:
            for r in rows:
                c.execute("INSERT INTO uploads VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                          (r["id"], pid, r["kind"], r["name"], r["path"], r["bytes"], json.dumps(r["info"]), now))
        return [self._one("SELECT * FROM uploads WHERE id = ?", (r["id"],)) for r in rows]

    def upload(self, uid: str) -> dict | None:
        return self._one("SELECT * FROM uploads WHERE id = ?", (uid,))

    def uploads(self, pid: str) -> list[dict]:
        return self._all("SELECT * FROM uploads WHERE project_id = ? ORDER BY created, name", (pid,))

    # ------------------------------------------------------------------ jobs
    def create_job(self, pid: str, kind: str, params: dict, queue: str) -> dict:
        jid, now = new_id(), time.time()
        with self.tx() as c:
            c.execute("INSERT INTO jobs (id, project_id, kind, params, queue, state, progress, result, created) "
                      "VALUES (?, ?, ?, ?, ?, 'queued', ?, '{}', ?)",
                      (jid, pid, kind, json.dumps(params), queue, json.dumps({"fraction": 0.0, "stage": "queued",
                                                                               "step": 0, "eta": None}), now))
        return self.job(jid)

    def job(self, jid: str) -> dict | None:
        return self._one("SELECT * FROM jobs WHERE id = ?", (jid,))

    def jobs(self, pid: str | None = None, states: tuple[str, ...] | None = None) -> list[dict]:
        sql, args = "SELECT * FROM jobs WHERE 1", []
        if pid is not None:
            sql, args = sql + " AND project_id = ?", [pid]
        if states:
            sql += f" AND state IN ({','.join('?' * len(states))})"
            args += list(states)
        return self._all(sql + " ORDER BY created", args)

    def count_jobs(self, states: tuple[str, ...]) -> int:
        """How many jobs of all projects are in one of ``states`` (the queue-length limit)."""
        with self._conn() as c:
            sql = f"SELECT COUNT(*) AS n FROM jobs WHERE state IN ({','.join('?' * len(states))})"
            return int(c.execute(sql, list(states)).fetchone()["n"])

    def claim_job(self, jid: str, lease: str) -> dict | None:
        """Take a queued job for the lease holder ``lease``; None when it is not queued (done,
        cancelled, or running under another live lease): that is what makes a duplicate queue
        message harmless."""
        now = time.time()
        with self.tx() as c:
            n = c.execute("UPDATE jobs SET state = 'running', lease = ?, heartbeat = ?, attempts = attempts + 1, "
                          "started = COALESCE(started, ?), error = NULL WHERE id = ? AND state = 'queued'",
                          (lease, now, now, jid)).rowcount
        return self.job(jid) if n else None

    def heartbeat(self, jid: str, lease: str) -> dict | None:
        """Renew the lease; returns ``{"cancel": bool, "pause": bool}``, or None when the lease is
        lost (the job was re-queued or finished elsewhere): the holder must stop without writing more."""
        with self.tx() as c:
            n = c.execute("UPDATE jobs SET heartbeat = ? WHERE id = ? AND lease = ? AND state = 'running'",
                          (time.time(), jid, lease)).rowcount
            if not n:
                return None
            row = c.execute("SELECT cancel, pause FROM jobs WHERE id = ?", (jid,)).fetchone()
            return {"cancel": bool(row["cancel"]), "pause": bool(row["pause"])}

    def update_job(self, jid: str, lease: str, **fields) -> bool:
        """Set ``progress`` / ``result`` (dicts) while holding the lease; False if it was lost."""
        sets = ", ".join(f"{k} = ?" for k in fields)
        vals = [json.dumps(v) for v in fields.values()]
        with self.tx() as c:
            return c.execute(f"UPDATE jobs SET {sets} WHERE id = ? AND lease = ? AND state = 'running'",
                             (*vals, jid, lease)).rowcount > 0

    def finish_job(self, jid: str, lease: str, state: str, error: str | None = None) -> bool:
        """End the lease with ``state`` done / failed / cancelled / paused, or back to queued (a
        worker that shuts down mid-job hands it back)."""
        assert state in JOB_STATES and state != "running"
        finished = None if state in ("queued", "paused") else time.time()
        with self.tx() as c:
            return c.execute("UPDATE jobs SET state = ?, error = ?, lease = NULL, finished = ? "
                             "WHERE id = ? AND lease = ? AND state = 'running'",
                             (state, error, finished, jid, lease)).rowcount > 0

    def request_cancel(self, jid: str) -> dict | None:
        """A queued job is cancelled at once; a running one is flagged (its worker stops it)."""
        with self.tx() as c:
            c.execute("UPDATE jobs SET state = 'cancelled', finished = ? WHERE id = ? AND state = 'queued'",
                      (time.time(), jid))
            c.execute("UPDATE jobs SET cancel = 1 WHERE id = ? AND state = 'running'", (jid,))
        return self.job(jid)

    def request_pause(self, jid: str) -> dict | None:
        """A queued job is paused at once; a running one is flagged (its worker stops it, training
        with a checkpoint)."""
        with self.tx() as c:
            c.execute("UPDATE jobs SET state = 'paused' WHERE id = ? AND state = 'queued'", (jid,))
            c.execute("UPDATE jobs SET pause = 1 WHERE id = ? AND state = 'running'", (jid,))
        return self.job(jid)

    def resume_job(self, jid: str) -> dict | None:
        """A paused, cancelled or failed job goes back to the queue (flags cleared); None when it
        is in no such state. The caller enqueues it."""
        with self.tx() as c:
            n = c.execute(f"UPDATE jobs SET state = 'queued', cancel = 0, pause = 0, error = NULL, finished = NULL "
                          f"WHERE id = ? AND state IN ({','.join('?' * len(RESUMABLE))})", (jid, *RESUMABLE)).rowcount
        return self.job(jid) if n else None

    def requeue_stale(self, lease_seconds: float) -> list[dict]:
        """Running jobs whose heartbeat is older than ``lease_seconds`` go back to queued (their
        worker died); returns them, for the caller to enqueue."""
        cutoff = time.time() - lease_seconds
        with self.tx() as c:
            rows = c.execute("SELECT * FROM jobs WHERE state = 'running' AND heartbeat < ?", (cutoff,)).fetchall()
            for r in rows:
                c.execute("UPDATE jobs SET state = 'queued', lease = NULL WHERE id = ?", (r["id"],))
        return rows

    # ------------------------------------------------------------------ workers
    def worker_seen(self, wid: str, info: dict) -> None:
        """A worker process says it is alive (every heartbeat)."""
        with self.tx() as c:
            c.execute("INSERT INTO workers VALUES (?, ?, ?) ON CONFLICT(id) DO UPDATE SET seen = excluded.seen, "
                      "info = excluded.info", (wid, json.dumps(info), time.time()))

    def worker_gone(self, wid: str) -> None:
        with self.tx() as c:
            c.execute("DELETE FROM workers WHERE id = ?", (wid,))

    def live_workers(self, within: float) -> list[dict]:
        return self._all("SELECT * FROM workers WHERE seen >= ?", (time.time() - within,))

    # ------------------------------------------------------------------ artifacts
    def add_artifact(self, pid: str, jid: str, name: str, path: str) -> dict:
        aid = new_id()
        with self.tx() as c:
            c.execute("DELETE FROM artifacts WHERE job_id = ? AND name = ?", (jid, name))  # a rerun replaces
            c.execute("INSERT INTO artifacts VALUES (?, ?, ?, ?, ?, ?)", (aid, pid, jid, name, path, time.time()))
        return self._one("SELECT * FROM artifacts WHERE id = ?", (aid,))

    def artifact(self, aid: str) -> dict | None:
        return self._one("SELECT * FROM artifacts WHERE id = ?", (aid,))

    def artifacts(self, *, job: str | None = None, project: str | None = None, name: str | None = None) -> list[dict]:
        sql, args = "SELECT * FROM artifacts WHERE 1", []
        for col, v in (("job_id", job), ("project_id", project), ("name", name)):
            if v is not None:
                sql, args = sql + f" AND {col} = ?", args + [v]
        return self._all(sql + " ORDER BY created", args)

    def latest_artifact(self, pid: str, name: str) -> dict | None:
        return self._one("SELECT * FROM artifacts WHERE project_id = ? AND name = ? ORDER BY created DESC LIMIT 1",
                         (pid, name))

    # ------------------------------------------------------------------ annotations
    def add_annotation(self, pid: str, body: dict) -> dict:
        aid, now = new_id(), time.time()
        with self.tx() as c:
            c.execute("INSERT INTO annotations VALUES (?, ?, ?, ?, ?)", (aid, pid, json.dumps(body), now, now))
        return self.annotation(aid)

    def annotation(self, aid: str) -> dict | None:
        return self._one("SELECT * FROM annotations WHERE id = ?", (aid,))

    def annotations(self, pid: str) -> list[dict]:
        return self._all("SELECT * FROM annotations WHERE project_id = ? ORDER BY created", (pid,))

    def update_annotation(self, aid: str, body: dict) -> dict | None:
        with self.tx() as c:
            c.execute("UPDATE annotations SET body = ?, updated = ? WHERE id = ?", (json.dumps(body), time.time(), aid))
        return self.annotation(aid)

    def delete_annotation(self, aid: str) -> bool:
        with self.tx() as c:
            return c.execute("DELETE FROM annotations WHERE id = ?", (aid,)).rowcount > 0

    # ------------------------------------------------------------------ measurements (issue 21)
    # Their own table, made on first use (CREATE TABLE IF NOT EXISTS) rather than by a numbered
    # migration: several features land in parallel, and a table that is only ever added needs no
    # ordering against theirs. Deleting a project deletes its measurements (ON DELETE CASCADE).
    _MEASUREMENTS = ("CREATE TABLE IF NOT EXISTS measurements (id TEXT PRIMARY KEY, project_id TEXT NOT NULL "
                     "REFERENCES projects(id) ON DELETE CASCADE, body TEXT NOT NULL, created REAL NOT NULL)")

    def _measurements_ready(self) -> None:
        if not getattr(self, "_measurements_made", False):
            with self.tx() as c:
                c.execute(self._MEASUREMENTS)
            self._measurements_made = True

    def add_measurement(self, pid: str, body: dict) -> dict:
        """Store one measurement (``body``: kind, points, plane, label, value) of project ``pid``."""
        self._measurements_ready()
        mid = new_id()
        with self.tx() as c:
            c.execute("INSERT INTO measurements VALUES (?, ?, ?, ?)", (mid, pid, json.dumps(body), time.time()))
        return self.measurement(mid)

    def measurement(self, mid: str) -> dict | None:
        self._measurements_ready()
        return self._one("SELECT * FROM measurements WHERE id = ?", (mid,))

    def measurements(self, pid: str) -> list[dict]:
        """The project's measurements, oldest first."""
        self._measurements_ready()
        return self._all("SELECT * FROM measurements WHERE project_id = ? ORDER BY created", (pid,))

    def delete_measurement(self, mid: str) -> bool:
        self._measurements_ready()
        with self.tx() as c:
            return c.execute("DELETE FROM measurements WHERE id = ?", (mid,)).rowcount > 0


# ---------------------------------------------------------------------------------------------
# Publishing (issue 22): tours and each project's publication record, in one block so that
# merges stay simple. Appended as a migration of its own; the methods join Store below.
MIGRATIONS.append("""
    CREATE TABLE tours (id TEXT PRIMARY KEY, project_id TEXT NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
        body TEXT NOT NULL, created REAL NOT NULL, updated REAL NOT NULL);
    CREATE TABLE publications (project_id TEXT PRIMARY KEY REFERENCES projects(id) ON DELETE CASCADE,
        body TEXT NOT NULL, updated REAL NOT NULL);
    """)
SCHEMA_VERSION = len(MIGRATIONS)


def _add_tour(self, pid: str, body: dict) -> dict:
    tid, now = new_id(), time.time()
    with self.tx() as c:
        c.execute("INSERT INTO tours VALUES (?, ?, ?, ?, ?)", (tid, pid, json.dumps(body), now, now))
    return self.tour(tid)


def _tour(self, tid: str) -> dict | None:
    return self._one("SELECT * FROM tours WHERE id = ?", (tid,))


def _tours(self, pid: str) -> list[dict]:
    return self._all("SELECT * FROM tours WHERE project_id = ? ORDER BY created", (pid,))


def _update_tour(self, tid: str, body: dict) -> dict | None:
    with self.tx() as c:
        c.execute("UPDATE tours SET body = ?, updated = ? WHERE id = ?", (json.dumps(body), time.time(), tid))
    return self.tour(tid)


def _delete_tour(self, tid: str) -> bool:
    with self.tx() as c:
        return c.execute("DELETE FROM tours WHERE id = ?", (tid,)).rowcount > 0


def _publication(self, pid: str) -> dict | None:
    """``{"licence": URI, "identifier", "lang", "published": time | None}`` or None."""
    row = self._one("SELECT * FROM publications WHERE project_id = ?", (pid,))
    return row["body"] if row else None


def _set_publication(self, pid: str, body: dict) -> dict:
    with self.tx() as c:
        c.execute("INSERT INTO publications VALUES (?, ?, ?) ON CONFLICT(project_id) DO UPDATE SET "
                  "body = excluded.body, updated = excluded.updated", (pid, json.dumps(body), time.time()))
    return self.publication(pid)


for _f, _name in ((_add_tour, "add_tour"), (_tour, "tour"), (_tours, "tours"), (_update_tour, "update_tour"),
                  (_delete_tour, "delete_tour"), (_publication, "publication"), (_set_publication, "set_publication")):
    _f.__name__ = _f.__qualname__ = _name
    setattr(Store, _name, _f)
