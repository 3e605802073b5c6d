"""viewer/server + cli/view without a browser: routes, MIME types, read-only and no traversal,
readable errors for bad asset directories and busy ports, and the printed URL."""

from __future__ import annotations

import http.client
import json
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from heritage_nerf.viewer import STATIC, ViewerError, check_asset_dir, serve


def _get(server, path, method="GET"):
    c = http.client.HTTPConnection(server.host, server.port, timeout=10)
    try:
        c.request(method, path)
        r = c.getresponse()
        return r.status, r.getheader("Content-Type"), r.read(), r.getheader("Content-Length")
    finally:
        c.close()


@pytest.fixture
def server(quad_asset):
    with serve(quad_asset, "127.0.0.1", 0) as s:
        yield s


def test_routes_and_mime_types(server, quad_asset):
    assert server.url == f"http://127.0.0.1:{server.port}/"
    st, ct, body, _ = _get(server, "/")
    assert st == 200 and ct.startswith("text/html") and b'id="app"' in body
    st, ct, body, _ = _get(server, "/?ui=0")
    assert st == 200 and ct.startswith("text/html")
    st, ct, _, _ = _get(server, "/app/viewer.js")
    assert st == 200 and ct.startswith("text/javascript")
    st, ct, body, _ = _get(server, "/asset/manifest.json")
    assert st == 200 and ct == "application/json" and json.loads(body)["format"] == "heritage-nerf-asset"
    st, ct, body, _ = _get(server, "/asset/shape0.mesh.bin")
    assert st == 200 and ct == "application/octet-stream" and body == (quad_asset / "shape0.mesh.bin").read_bytes()
    st, ct, body, _ = _get(server, "/asset/shape0.pngfeat0.png")
    assert st == 200 and ct == "image/png" and body == (quad_asset / "shape0.pngfeat0.png").read_bytes()
    st, _, body, length = _get(server, "/asset/mlp.json", "HEAD")
    assert st == 200 and body == b"" and int(length) == (quad_asset / "mlp.json").stat().st_size


def test_read_only_and_no_traversal(server, quad_asset, tmp_path):
    (tmp_path / "secret.txt").write_text("no")
    (quad_asset / ".hidden").write_text("no")
    (quad_asset / "sub").mkdir()
    (quad_asset / "sub" / "x.json").write_text("{}")
    os.symlink(tmp_path / "secret.txt", quad_asset / "link.txt")
    for path in ["/asset/../secret.txt", "/asset/%2e%2e/secret.txt", "/asset/..%2fsecret.txt",
                 "/asset/%2e%2e%2fquad%2fmanifest.json", "/asset/.hidden", "/asset/sub/x.json", "/asset/",
                 "/asset/link.txt", "/app/../index.html", "/server.py", "/asset/nothere.png", "/asset/%00"]:
        st, ct, body, _ = _get(server, path)
        assert st == 404, path
        assert b"no" != body
    assert _get(server, "/asset/manifest.json", "POST")[0] == 405
    assert _get(server, "/asset/manifest.json", "DELETE")[0] == 405


def test_bad_asset_directories_say_why(tmp_path, quad_asset):
    with pytest.raises(ViewerError, match="not a directory"):
        serve(tmp_path / "missing", port=0)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ViewerError, match="not a baked asset"):
        serve(tmp_path / "empty", port=0)
    man = quad_asset / "manifest.json"
    good = man.read_text()
    man.write_text("{oops")
    with pytest.raises(ViewerError, match="not valid JSON"):
        check_asset_dir(quad_asset)
    man.write_text(json.dumps({**json.loads(good), "version": 9}))
    with pytest.raises(ViewerError, match="version 9"):
        check_asset_dir(quad_asset)
    man.write_text(good)
    (quad_asset / "shape0.pngfeat1.png").unlink()
    with pytest.raises(ViewerError, match="shape0.pngfeat1.png is missing"):
        check_asset_dir(quad_asset)
    serve(quad_asset, port=0, check=False).shutdown()  # the page itself reports such assets


def test_busy_port(quad_asset):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(ViewerError, match=f"127.0.0.1:{port}.*another --port"):
            serve(quad_asset, "127.0.0.1", port)


def test_cli_errors_exit_2(tmp_path, capsys):
    from heritage_nerf.cli.main import main

    assert main(["view", str(tmp_path / "missing")]) == 2
    assert "hnerf view: error:" in capsys.readouterr().err
    assert main(["view", str(tmp_path), "--port", "70000"]) == 2


def test_cli_prints_the_url_and_serves(quad_asset):
    env = {**os.environ, "OMP_WAIT_POLICY": "PASSIVE", "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "heritage_nerf.cli.main", "view", str(quad_asset), "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = proc.stdout.readline()
        assert "http://127.0.0.1:" in line, line + proc.stderr.read()
        url = line.split("at ", 1)[1].split()[0]
        host, port = url[len("http://"):].rstrip("/").rsplit(":", 1)
        c = http.client.HTTPConnection(host, int(port), timeout=10)
        c.request("GET", "/asset/manifest.json")
        assert c.getresponse().status == 200
        c.close()
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            rc = proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
    assert rc == 0


def test_built_viewer_is_in_the_package():
    assert (STATIC / "index.html").is_file() and (STATIC / "app" / "viewer.js").is_file()
    assert (STATIC / "build-info.json").is_file()
    assert Path(STATIC).parent.name == "viewer"


def _send(server, method, path, body=None, headers=None):
    c = http.client.HTTPConnection(server.host, server.port, timeout=10)
    try:
        data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
        h = {"Content-Type": "application/json", **(headers or {})}
        c.request(method, path, body=data, headers=h)
        r = c.getresponse()
        return r.status, json.loads(r.read() or b"null")
    finally:
        c.close()


def test_measurements_are_saved_beside_the_asset(server, quad_asset):
    st, got = _send(server, "GET", "/api/measurements")
    assert st == 200 and got["writable"] and got["measurements"] == [] and got["scale"]["method"] == "none"
    assert not (quad_asset / "measurements.json").exists()
    st, m = _send(server, "POST", "/api/measurements",
                  {"kind": "distance", "points": [[0, 0, 0], [3, 4, 0]], "label": "plinth", "value": 99})
    assert st == 201 and m["value"] == 5.0 and m["label"] == "plinth" and m["text"] and m["id"]
    st, m2 = _send(server, "POST", "/api/measurements", {"kind": "angle", "points": [[1, 0, 0], [0, 0, 0], [0, 1, 0]]})
    assert st == 201 and abs(m2["value"] - 90.0) < 1e-9 and m2["unit"] == "degrees"
    stored = json.loads((quad_asset / "measurements.json").read_text())
    assert [s["kind"] for s in stored] == ["distance", "angle"] and stored[0]["points"] == [[0, 0, 0], [3, 4, 0]]
    assert set(stored[0]) >= {"kind", "points", "plane", "label", "value", "unit", "text", "created", "id"}
    st, got = _send(server, "GET", "/api/measurements")
    assert [g["id"] for g in got["measurements"]] == [m["id"], m2["id"]]
    st, _ = _send(server, "DELETE", f"/api/measurements/{m['id']}")
    assert st == 200
    assert [s["id"] for s in json.loads((quad_asset / "measurements.json").read_text())] == [m2["id"]]
    assert _send(server, "DELETE", f"/api/measurements/{m['id']}")[0] == 404


@pytest.mark.parametrize("body, status, words", [
    ({"kind": "distance", "points": [[0, 0, 0]]}, 422, "exactly 2"),
    ({"kind": "distance", "points": [[0, 0, 0], [1, None, 0]]}, 422, "point 2"),
    ({"kind": "volume", "points": []}, 422, "kind must be one of"),
    ({"kind": "distance", "points": [[0, 0, 0], [1, 0, 0]], "label": 5}, 422, "label"),
    ([1, 2], 422, "JSON object"),
    (b"{oops", 400, "not valid JSON"),
])
def test_bad_measurements_are_refused_and_nothing_is_written(server, quad_asset, body, status, words):
    st, got = _send(server, "POST", "/api/measurements", body)
    assert st == status and words in got["detail"], got
    assert not (quad_asset / "measurements.json").exists()


def test_writes_refused_read_only_from_other_sites_and_over_a_damaged_file(quad_asset):
    m = {"kind": "distance", "points": [[0, 0, 0], [1, 0, 0]]}
    with serve(quad_asset, "127.0.0.1", 0, writable=False) as s:
        assert _send(s, "GET", "/api/measurements")[1]["writable"] is False
        st, got = _send(s, "POST", "/api/measurements", m)
        assert st == 403 and "--read-only" in got["detail"]
    with serve(quad_asset, "127.0.0.1", 0) as s:
        st, got = _send(s, "POST", "/api/measurements", m, {"Origin": "https://evil.example"})
        assert st == 403 and "own page" in got["detail"]
        assert _send(s, "POST", "/api/measurements", m, {"Content-Type": "text/plain"})[0] == 415
        assert not (quad_asset / "measurements.json").exists()
        assert _send(s, "POST", "/api/measurements", m, {"Origin": f"http://127.0.0.1:{s.port}"})[0] == 201
        (quad_asset / "measurements.json").write_text("{damaged")
        st, got = _send(s, "POST", "/api/measurements", m)
        assert st == 409 and "move it aside" in got["detail"]
        assert (quad_asset / "measurements.json").read_text() == "{damaged"
        listing = _send(s, "GET", "/api/measurements")[1]
        assert listing["writable"] is False and "cannot be read" in listing["problem"]
