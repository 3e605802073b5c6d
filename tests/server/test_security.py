"""The security review's checks, on the real app in this process (no worker needed): the token on
HTTP, WebSocket and the login cookie, CORS closed, security headers, oversized JSON, path
traversal in every route that takes a name or id, and no server path or traceback in any answer."""

from __future__ import annotations

import sqlite3

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from heritage_nerf.server import auth
from heritage_nerf.server.app import create_app
from heritage_nerf.server.config import ServerConfig

TOKEN = "s3cret-token-for-tests"
SECRET = "TOP-SECRET-FILE-CONTENT"
# dot segments written plainly ("..") are removed by the HTTP client itself; these reach the server
TRAVERSALS = ["%2e%2e", "%2e%2e%2fheritage.db", "..%2F..%2Fheritage.db", "..%5cheritage.db", "%2e%2e%2fsecret.txt",
              "....//secret.txt", "/etc/passwd", "%00", "secret.txt", "heritage.db", "a" * 300]


@pytest.fixture(scope="module")
def app_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("sec") / "data"
    app = create_app(ServerConfig(data_dir=d, token=TOKEN))
    (d / "secret.txt").write_text(SECRET)
    with TestClient(app, headers={"Authorization": f"Bearer {TOKEN}"}) as c:
        yield c, d


def _clean(r, data_dir) -> None:
    """No server path, traceback or stored secret in an answer."""
    text = r.text
    assert str(data_dir) not in text and "Traceback" not in text and SECRET not in text, text[:300]
    assert "/tmp/" not in text and 'File "' not in text, text[:300]


def test_token_on_http_websocket_and_cookie(app_dir):
    c, d = app_dir
    bare = TestClient(c.app)
    assert bare.get("/api/health").status_code == 401
    assert bare.get("/api/health", headers={"Authorization": "Bearer wrong"}).status_code == 401
    assert bare.get(f"/api/health?token={TOKEN}").status_code == 401  # ?token= is for WebSockets only
    assert bare.get("/", follow_redirects=False).headers["location"] == "/login"
    assert c.get("/api/health").json()["ok"] is True
    with pytest.raises(WebSocketDisconnect) as e:
        with bare.websocket_connect("/api/jobs/0123456789abcdef/events"):
            pass
    assert e.value.code == 4401
    with bare.websocket_connect(f"/api/jobs/0123456789abcdef/events?token={TOKEN}") as ws:
        assert "no job" in ws.receive_json()["message"]
    r = bare.post("/api/login", data={"token": "wrong"}, follow_redirects=False)
    assert r.status_code == 401 and "set-cookie" not in r.headers
    r = bare.post("/api/login", data={"token": TOKEN}, follow_redirects=False)
    cookie = r.headers["set-cookie"].lower()
    assert r.status_code == 303 and "httponly" in cookie and "samesite=strict" in cookie and "path=/" in cookie
    assert bare.get("/api/health").status_code == 200  # the cookie now carries the token
    assert TestClient(c.app).get("/api/health", headers={"Cookie": "hnerf_token=wrong"}).status_code == 401


def test_token_is_compared_in_constant_time(app_dir, monkeypatch):
    """Every check goes through hmac.compare_digest (a plain == leaks the token's prefix by timing)."""
    c, _ = app_dir
    calls = []
    real = auth.hmac.compare_digest

    def spy(a, b):
        calls.append((a, b))
        return real(a, b)

    monkeypatch.setattr(auth.hmac, "compare_digest", spy)
    bare = TestClient(c.app)
    assert bare.get("/api/health", headers={"Authorization": "Bearer s3cret-token-for-XXXXX"}).status_code == 401
    assert bare.get("/api/health", headers={"Cookie": f"hnerf_token={TOKEN}"}).status_code == 200
    assert [a for a, _ in calls] == [b"s3cret-token-for-XXXXX", TOKEN.encode()]
    bare.post("/api/login", data={"token": "s3cret-token-for-YYYYY"})
    assert calls[-1][0] == b"s3cret-token-for-YYYYY"  # the login form too


def test_cors_is_closed_by_default(app_dir):
    c, _ = app_dir
    evil = {"Origin": "https://evil.example"}
    r = c.get("/api/projects", headers=evil)
    assert r.status_code == 200 and "access-control-allow-origin" not in r.headers
    r = c.options("/api/projects", headers={**evil, "Access-Control-Request-Method": "POST",
                                             "Access-Control-Request-Headers": "authorization, content-type"})
    assert "access-control-allow-origin" not in r.headers and r.status_code >= 400


def test_security_headers_and_page_policy(app_dir):
    c, _ = app_dir
    for path in ("/api/health", "/login", "/api/projects/nope"):
        h = TestClient(c.app).get(path, headers=c.headers).headers
        # the login page's forms must send their Origin (the same-origin check of writes): its
        # referrer goes to this origin only, never to another site
        policy = "same-origin" if path == "/login" else "no-referrer"
        assert h["x-content-type-options"] == "nosniff" and h["referrer-policy"] == policy, path
    h = c.get("/login").headers
    csp = h["content-security-policy"]
    assert "script-src 'self';" in csp and "unsafe-eval" not in csp and "frame-ancestors 'self'" in csp
    assert "object-src 'none'" in csp
    assert "frame-ancestors *" in c.get("/login?embed=1").headers["content-security-policy"]  # embeddable pages
    assert "content-security-policy" not in c.get("/api/health").headers  # JSON is no page


def test_oversized_json_is_refused_before_it_is_read_and_nothing_is_stored(app_dir):
    c, _ = app_dir
    before = len(c.get("/api/projects").json())
    big = b'{"title": "' + b"x" * (5 << 20) + b'"}'
    r = c.post("/api/projects", content=big, headers={"Content-Type": "application/json"})
    assert r.status_code == 413 and "limit" in r.json()["detail"]

    def chunked():  # no Content-Length: counted while it is read
        yield b'{"title": "'
        for _ in range(6):
            yield b"y" * (1 << 20)
        yield b'"}'

    r = c.post("/api/projects", content=chunked(), headers={"Content-Type": "application/json"})
    assert r.status_code == 413 and "limit" in r.json()["detail"], r.text
    assert len(c.get("/api/projects").json()) == before
    assert c.post("/api/projects", json={"title": "small"}).status_code == 200


def test_path_traversal_in_every_route_with_a_name_or_id(app_dir):
    """Every GET route's path parameters, one at a time, given traversal names: a 4xx, no file."""
    c, d = app_dir
    pid = c.post("/api/projects", json={"title": "trav"}).json()["id"]
    tried = 0
    for path, ops in c.get("/openapi.json").json()["paths"].items():
        if "{" not in path or "get" not in ops:
            continue
        params = [p.split("}")[0] for p in path.split("{")[1:]]
        for target in params:
            for bad in TRAVERSALS:
                url = path
                for p in params:
                    url = url.replace("{" + p + "}", bad if p == target else (pid if p == "pid" else "0"))
                r = c.get(url)
                tried += 1
                assert 400 <= r.status_code < 500, (url, r.status_code)
                _clean(r, d)
    assert tried >= 8 * len(TRAVERSALS)


def test_a_server_defect_is_one_sentence_without_traceback_or_paths(app_dir):
    """A corrupted database row makes a route fail: the client reads a sentence, no traceback."""
    c, d = app_dir
    pid = c.post("/api/projects", json={"title": "to break"}).json()["id"]
    with sqlite3.connect(d / "heritage.db") as db:
        db.execute("UPDATE projects SET meta = ? WHERE id = ?", ("{not json", pid))
    try:
        r = TestClient(c.app, raise_server_exceptions=False, headers=c.headers).get(f"/api/projects/{pid}")
        assert r.status_code == 500 and "server's log" in r.json()["detail"]
        _clean(r, d)
    finally:
        with sqlite3.connect(d / "heritage.db") as db:
            db.execute("DELETE FROM projects WHERE id = ?", (pid,))
