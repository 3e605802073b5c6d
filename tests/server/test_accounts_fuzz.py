"""schemathesis over the whole API of a real ``hnerf serve`` with accounts on: once with an editor's
login cookie (and this server's Origin, as the app's own requests carry it), once with nothing --
no answer may be a 5xx (oEmbed's 501 is the protocol's own and is left out, as in the reliability
benchmark). A fixed seed and a small budget keep it to about a minute."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from server_helpers import Server

from heritage_nerf.server.accounts import Accounts
from heritage_nerf.server.storage import Store


def _schemathesis(url: str, schema: Path, headers: list[str], out: Path, exclude: str) -> dict:
    exe = Path(sys.executable).with_name("schemathesis")
    if not exe.exists():
        pytest.skip("schemathesis is not installed (pip install -e '.[dev]')")
    report = out / "report.json"
    cmd = [str(exe), "run", str(schema), "--url", url, "-n", "2", "--seed", "30", "-c", "not_a_server_error",
           "-w", "1", "--max-time", "40", "--report", "json", "--report-json-path", str(report),
           "--request-timeout", "30", "--generation-deterministic", "--exclude-path-regex", exclude]
    for h in headers:
        cmd += ["-H", h]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=200, cwd=out)
    assert report.is_file(), r.stdout[-2000:] + r.stderr[-2000:]
    return json.loads(report.read_text())


@pytest.mark.parametrize("who", ["editor", "anonymous"])
def test_no_server_error_with_accounts_on(who, tmp_path):
    data = tmp_path / "data"
    Accounts(Store(data)).add("alice", "alice-password", "editor")
    srv = Server(data, workers=0).start()
    try:
        r = httpx.post(f"{srv.url}/api/login", data={"name": "alice", "password": "alice-password"},
                       headers={"Origin": srv.url})
        assert r.status_code == 303, r.text
        cookie = r.cookies["hnerf_session"]
        out = tmp_path / "fuzz"
        out.mkdir()
        schema = out / "openapi.json"  # an anonymous caller may not read it: fetched logged in
        schema.write_text(httpx.get(f"{srv.url}/openapi.json", cookies={"hnerf_session": cookie}).text)
        headers = [f"Cookie: hnerf_session={cookie}", f"Origin: {srv.url}"] if who == "editor" else []
        # the editor's run must not log itself out half-way (then it would be the anonymous run again)
        exclude = "^/oembed$" + ("|^/api/logout$" if who == "editor" else "")
        d = _schemathesis(srv.url, schema, headers, out, exclude)
        assert d["test_cases"]["generated"] > 40
        assert d["test_cases"]["with_failures"] == 0 and not d.get("errors"), json.dumps(d.get("failures"))[:2000]
    finally:
        srv.stop()
        shutil.rmtree(tmp_path / "fuzz", ignore_errors=True)
