"""The reliability benchmark's CI mode (benchmarks/reliability_bench.py --short), run whole from
the default suite: real ``hnerf serve`` / ``hnerf worker`` processes, three kill -9s (twice a
worker in training, once the web process during an upload), the disk-full upload on a real tmpfs
(skipped inside without root), schemathesis with a fixed seed and example budget over the whole
API with the token on -- and nothing lost; then the same with accounts on (``--accounts``: the
faults as an editor's API token, schemathesis with an editor's login cookie and with no credential,
every write route called anonymously on real ids). About a minute each on 2 cores; the table of the
arithmetic is checked without processes, and the anonymous-write check against an open server,
where it must find the writes that went through."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benchmarks"))

import pytest  # noqa: E402
import reliability_bench  # noqa: E402


@pytest.mark.parametrize("auth", ["token", "accounts"])
def test_short_mode_survives_its_faults_and_loses_nothing(auth, tmp_path):
    out = tmp_path / "short.json"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO / "src")}
    flags = ["--accounts"] if auth == "accounts" else []
    r = subprocess.run([sys.executable, str(REPO / "benchmarks" / "reliability_bench.py"), "--short", *flags, "--json",
                        str(out)], capture_output=True, text=True, timeout=300, env=env, cwd=REPO)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    res = json.loads(out.read_text())
    tried = {t["what"]: t for t in res["tried"]}
    kills = sum(t["times"] for w, t in tried.items() if w.startswith("kill -9"))
    notes = [n for t in tried.values() for n in t["notes"]]
    # on a fast machine the tiny training may end before the second kill: the bench says so
    assert kills == 3 or (kills == 2 and any("over before a kill" in n for n in notes)), tried
    assert all(t["lost"] == 0 for t in tried.values()) and res["lost"] == 0
    worker = next(t for w, t in tried.items() if w.startswith("kill -9 worker"))
    assert worker["jobs"] == worker["done"] == 1  # the killed job resumed and finished
    disk = tried["disk full during upload"]
    assert disk["times"] == 1 or any("skipped" in n for n in disk["notes"])
    st, so, *anon = res["fuzz"]  # the whole API; GET /oembed against its documented statuses (501 is the spec's)
    assert st["cases"] > 50 and st["bad"] == 0
    assert "/oembed" in so["what"] and so["cases"] > 0 and so["bad"] == 0
    if auth == "token":
        assert "(token on)" in st["what"] and anon == []
    else:  # logged in, then with nothing: no 5xx; every write route refused anonymously, nothing changed
        assert "login cookie" in st["what"]
        fz, writes = anon
        assert "anonymous" in fz["what"] and fz["cases"] > 50 and fz["bad"] == 0
        assert writes["cases"] >= 2 * 24 and writes["bad"] == 0, writes
    assert "lost / broken: 0" in r.stdout


def test_the_anonymous_write_check_finds_writes_an_open_server_lets_through(tmp_path):
    """Without accounts or a token the loopback server is open: the check must report its writes
    (not a 401) and the changed data dir, or it could not fail on a server with accounts either."""
    from reliability.fuzz import anonymous_writes
    from reliability.harness import Server

    srv = Server(tmp_path / "data", workers=0).start()
    try:
        with srv.client() as c:
            pid = c.post("/api/projects", json={"title": "open"}).json()["id"]
            schema = c.get("/openapi.json").json()
        f = anonymous_writes(srv.url, schema, tmp_path / "data", {"pid": pid})
    finally:
        srv.stop()
    assert f.cases >= 2 * 24 and f.bad > 10
    assert any(e.startswith("PUT /api/projects/" + pid + ": 200") for e in f.examples[:-1]), f.examples[:5]
    assert f.examples[-1].startswith("the data dir changed: ")


def test_table_counts_kills_and_shows_every_row():
    res = {"tried": [{"what": "kill -9 worker (train)", "times": 2, "jobs": 1, "done": 1, "failed_clearly": 0,
                      "lost": 0, "notes": []},
                     {"what": "disk full during upload", "times": 1, "jobs": 0, "done": 0, "failed_clearly": 0,
                      "lost": 1, "notes": ["upload on a full disk: 500"]}],
           "fuzz": [{"what": "schemathesis", "cases": 120, "bad": 0, "notes": [], "examples": []}],
           "load": {"users": 2, "photos": 3, "seconds": 5, "requests": 10, "failures": 0, "idle_steps_s": 10.0,
                    "loaded_steps_s": 9.0, "notes": [],
                    "endpoints": [{"name": "GET /api/projects", "n": 10, "fail": 0, "p50": 12.0, "p99": 40.0}]}}
    md = reliability_bench.table(res, "full", 120, 3.0)
    assert "### Faults (2 kill -9 in all)" in md
    assert "| disk full during upload | 1 | 0 | 0 | 0 | **1** |" in md and "upload on a full disk: 500" in md
    assert "| schemathesis | 120 | **0** |" in md
    assert "ratio **0.90**" in md and "| GET /api/projects | 10 | 0 | 12 | 40 |" in md
