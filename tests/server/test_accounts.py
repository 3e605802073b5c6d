"""Accounts, roles and public publishing (issue 30) on the real app in this process (no worker):
who may read or change what, as an outsider, a viewer, an editor and an owner would try it."""

from __future__ import annotations

import re
import time

import pytest
from fastapi.testclient import TestClient

from heritage_nerf.server.access import POLICY
from heritage_nerf.server.app import create_app
from heritage_nerf.server.config import ServerConfig
from heritage_nerf.server.route_table import app_routes

HOST = "http://testserver"
SAME = {"Origin": HOST}
PASSWORDS = {"root": "root-password", "alice": "alice-password", "bob": "bob-password", "vic": "vic-password"}


def _login(app, name: str) -> TestClient:
    c = TestClient(app, headers=SAME)
    r = c.post("/api/login", data={"name": name, "password": PASSWORDS[name]}, follow_redirects=False)
    assert r.status_code == 303, r.text
    return c


@pytest.fixture()
def team(tmp_path):
    """An app with four accounts (root admin, alice and bob editors, vic viewer) and alice's project
    in which vic is a viewer and bob an editor."""
    app = create_app(ServerConfig(data_dir=tmp_path / "data"))
    acc = app.state.platform.accounts
    for name, role in (("root", "admin"), ("alice", "editor"), ("bob", "editor"), ("vic", "viewer")):
        acc.add(name, PASSWORDS[name], role)
    with TestClient(app) as _:  # runs the lifespan once
        pass
    c = {name: _login(app, name) for name in PASSWORDS}
    pid = c["alice"].post("/api/projects", json={"title": "Bell", "creator": "Parish of St Mary",
                                                  "description": "A bronze bell.\n\nCast in 1702."}).json()["id"]
    for name, role in (("vic", "viewer"), ("bob", "editor")):
        assert c["alice"].put(f"/api/projects/{pid}/members", json={"name": name, "role": role}).status_code == 200
    return app, c, pid


def test_a_server_without_accounts_or_token_is_open_as_before(tmp_path):
    app = create_app(ServerConfig(data_dir=tmp_path / "data"))
    c = TestClient(app, base_url="http://127.0.0.1:8000")
    assert c.get("/api/me").json() == {"kind": "open", "name": "open", "role": "admin", "accounts": False}
    pid = c.post("/api/projects", json={"title": "x"}).json()["id"]  # a script: no Origin, no credential
    assert c.delete(f"/api/projects/{pid}").json() == {"deleted": pid}
    # ... but another site cannot drive it from a visitor's browser (a foreign Origin)
    r = c.post("/api/projects", json={"title": "x"}, headers={"Origin": "http://evil.example"})
    assert r.status_code == 403 and "another site" in r.json()["detail"]
    assert c.get("/api/projects").json() == []
    # nor by pointing its own name at this machine (DNS rebinding): same-origin with itself, so
    # its Origin passes, but it names its own host; reads are refused as much as writes
    rebound = TestClient(app, base_url="http://evil.example:8000", headers={"Origin": "http://evil.example:8000"})
    for r in (rebound.get("/api/projects"), rebound.post("/api/projects", json={"title": "x"})):
        assert r.status_code == 403 and "answers only as 127.0.0.1" in r.json()["detail"]
    assert c.get("/api/projects").json() == []
    for host in ("http://localhost:8000", "http://[::1]:8000", "http://app.localhost"):
        assert TestClient(app, base_url=host).get("/api/health").status_code == 200


def test_login_cookie_logout_and_no_user_enumeration(team):
    app, c, _ = team
    bare = TestClient(app, headers=SAME)
    r = bare.post("/api/login", data={"name": "alice", "password": PASSWORDS["alice"]}, follow_redirects=False)
    cookie = r.headers["set-cookie"].lower()
    assert "hnerf_session=" in cookie and "httponly" in cookie and "samesite=strict" in cookie
    assert "secure" not in cookie  # plain http (a https --public-url sets it: test_proxy_settings)
    assert bare.get("/api/me").json()["name"] == "alice"
    wrong_pw = bare.post("/api/login", data={"name": "alice", "password": "nope-nope"})
    no_user = bare.post("/api/login", data={"name": "mallory", "password": "nope-nope"})
    assert wrong_pw.status_code == no_user.status_code == 401 and wrong_pw.json() == no_user.json()
    # the same work either way: an unknown name is verified against a dummy argon2 hash
    t = [time.perf_counter()]
    for name in ("alice", "mallory"):
        bare.post("/api/login", data={"name": name, "password": "nope-nope"})
        t.append(time.perf_counter())
    assert (t[2] - t[1]) > 0.3 * (t[1] - t[0]), t
    assert bare.post("/api/logout", follow_redirects=False).status_code == 303
    assert bare.get("/api/me").status_code == 401  # the session is gone on the server too


def test_failed_logins_are_limited_per_address(team):
    app, _, _ = team
    bare = TestClient(app, headers=SAME)
    codes = [bare.post("/api/login", data={"name": "bob", "password": "guess-guess"}).status_code for _ in range(11)]
    assert codes == [401] * 10 + [429]
    r = bare.post("/api/login", data={"name": "bob", "password": PASSWORDS["bob"]})
    assert r.status_code == 429 and "Retry-After" in r.headers  # even the right one, until a minute passes


def test_roles_on_a_project(team):
    app, c, pid = team
    # viewer: opens and measures, changes nothing
    assert c["vic"].get(f"/api/projects/{pid}").status_code == 200
    r = c["vic"].put(f"/api/projects/{pid}", json={"title": "mine"})
    assert r.status_code == 403 and r.json()["detail"] == (
        f"account 'vic' is a viewer of project {pid}: only an editor or the owner may change it")
    assert c["vic"].delete(f"/api/projects/{pid}").status_code == 403
    note = {"title": "n", "anchor": [0, 0, 0]}
    assert c["vic"].post(f"/api/projects/{pid}/annotations", json=note).status_code == 403
    # measuring passes the access check (it is 404 here only because the project has no asset yet)
    r = c["vic"].post(f"/api/projects/{pid}/measurements", json={"kind": "distance", "points": [[0, 0, 0], [1, 0, 0]]})
    assert r.status_code not in (401, 403), r.text
    assert c["vic"].post("/api/projects", json={"title": "v"}).status_code == 403  # a viewer creates nothing
    # editor of alice's project: edits it, cannot delete it nor give roles
    assert c["bob"].put(f"/api/projects/{pid}", json={"title": "Bell (edited)"}).status_code == 200
    r = c["bob"].delete(f"/api/projects/{pid}")
    assert r.status_code == 403 and "only the owner may delete it" in r.json()["detail"]
    assert c["bob"].put(f"/api/projects/{pid}/members", json={"name": "bob", "role": "owner"}).status_code == 403
    # bob's own project: alice has no role on it, so for her it does not exist (no id probing)
    other = c["bob"].post("/api/projects", json={"title": "bob's"}).json()["id"]
    for method, url in (("GET", f"/api/projects/{other}"), ("PUT", f"/api/projects/{other}"),
                        ("DELETE", f"/api/projects/{other}"), ("GET", f"/api/projects/{other}/uploads"),
                        ("GET", f"/api/projects/{other}/paradata.json"), ("GET", f"/p/{other}")):
        r = c["alice"].request(method, url, json={"title": "x"} if method == "PUT" else None)
        assert r.status_code == 404 and r.json()["detail"].startswith(f"no project '{other}'"), (url, r.text)
    assert [p["id"] for p in c["alice"].get("/api/projects").json()] == [pid]
    # ... nor do its jobs, their artifacts and live channel, reached by their own ids
    store = app.state.platform.store
    jid = store.create_job(other, "process", {}, "cpu")["id"]
    aid = store.add_artifact(other, jid, "metrics", f"jobs/{jid}/metrics.json")["id"]
    for method, url in (("GET", f"/api/jobs/{jid}"), ("POST", f"/api/jobs/{jid}/cancel"),
                        ("GET", f"/api/artifacts/{aid}"), ("GET", f"/api/jobs/{jid}/evaluation/0")):
        r = c["alice"].request(method, url)
        assert r.status_code == 404 and r.json()["detail"].startswith(f"no project '{other}'"), (url, r.text)
    from starlette.websockets import WebSocketDisconnect

    with pytest.raises(WebSocketDisconnect) as e:
        with c["alice"].websocket_connect(f"/api/jobs/{jid}/events") as ws:
            ws.receive_json()
    assert e.value.code == 4404
    with pytest.raises(WebSocketDisconnect) as e:  # another site's page opening it with bob's cookie
        with c["bob"].websocket_connect(f"/api/jobs/{jid}/events", headers={"Origin": "http://evil.example"}) as ws:
            ws.receive_json()
    assert e.value.code == 4403
    with c["bob"].websocket_connect(f"/api/jobs/{jid}/events") as ws:  # from this origin
        assert ws.receive_json()["type"]
    assert c["bob"].get(f"/api/jobs/{jid}").json()["id"] == jid
    assert sorted(p["id"] for p in c["root"].get("/api/projects").json()) == sorted([pid, other])  # admin: all
    # the only owner cannot be removed; the owner deletes
    r = c["alice"].put(f"/api/projects/{pid}/members", json={"name": "alice", "role": None})
    assert r.status_code == 409
    assert c["alice"].delete(f"/api/projects/{pid}").json() == {"deleted": pid}


def test_cookie_writes_need_this_origin_and_api_tokens_do_not(team):
    app, c, pid = team
    cookie = c["alice"].cookies.get("hnerf_session")
    raw = TestClient(app, cookies={"hnerf_session": cookie})
    for headers in ({}, {"Origin": "http://evil.example"}, {"Origin": "null"},
                    {"Referer": "http://evil.example/page"}):
        r = raw.put(f"/api/projects/{pid}", json={"title": "csrf"}, headers=headers)
        assert r.status_code == 403 and "another site" in r.json()["detail"], headers
    assert raw.put(f"/api/projects/{pid}", json={"title": "ok"}, headers={"Referer": f"{HOST}/"}).status_code == 200
    token = c["alice"].post("/api/me/token").json()["token"]
    script = TestClient(app, headers={"Authorization": f"Bearer {token}"})
    assert script.put(f"/api/projects/{pid}", json={"title": "by script"}).status_code == 200
    assert script.get("/api/me").json()["name"] == "alice"
    assert TestClient(app, headers={"Authorization": "Bearer hn_wrong"}).get(f"/p/{pid}").status_code == 401
    c["alice"].post("/api/me/token")  # a new token: the old one stops working
    assert script.get("/api/me").status_code == 401


def test_accounts_are_managed_by_admins_only(team):
    app, c, _ = team
    assert c["alice"].get("/api/users").status_code == 403
    assert c["alice"].post("/api/users", json={"name": "eve", "password": "eve-password"}).status_code == 403
    r = c["root"].post("/api/users", json={"name": "eve", "password": "eve-password", "role": "viewer"})
    assert r.status_code == 200 and "pw_hash" not in r.json()
    assert c["root"].post("/api/users", json={"name": "eve", "password": "x"}).status_code == 422
    assert "hash" not in str(c["root"].get("/api/users").json())
    # the first-run form is gone once an account exists (and never served to a non-local client)
    late = TestClient(app, headers=SAME).post("/api/setup", data={"name": "z", "password": "z-password"})
    assert late.status_code == 403


def test_publishing_opens_exactly_the_public_routes_and_unpublishing_closes_them(team):
    app, c, pid = team
    anon = TestClient(app)
    public = [f"/p/{pid}", f"/embed/{pid}/", f"/api/projects/{pid}/paradata.json",
              f"/api/projects/{pid}/metadata.jsonld", f"/oembed?url={HOST}/p/{pid}"]
    assert [anon.get(u).status_code for u in public] == [404] * 5  # not published: as if absent
    assert c["alice"].put(f"/api/projects/{pid}/publication", json={"licence": "CC-BY-4.0"}).status_code == 200
    assert c["vic"].post(f"/api/projects/{pid}/publish").status_code == 403
    assert c["alice"].post(f"/api/projects/{pid}/publish").json()["links"]["public"] == f"{HOST}/p/{pid}"
    assert [anon.get(u).status_code for u in public] == [200] * 5
    page = anon.get(f"/p/{pid}").text
    assert "<h1>Bell</h1>" in page and "Parish of St Mary" in page and "<p>Cast in 1702.</p>" in page
    assert "CC BY 4.0" in page and f'src="{HOST}/embed/{pid}/?embed=1"' in page
    # the rest of the project stays closed, to reads and writes alike
    for url in (f"/api/projects/{pid}", f"/api/projects/{pid}/uploads", f"/api/projects/{pid}/jobs",
                f"/api/projects/{pid}/annotations", f"/api/projects/{pid}/archive.zip",
                f"/api/projects/{pid}/publication", f"/api/projects/{pid}/members", "/api/projects"):
        assert anon.get(url).status_code == 401, url
    assert anon.delete(f"/api/projects/{pid}").status_code == 401
    # the photos only when the licence form says so (here the project has no scene: past the access
    # check, the route's own 404 says that instead of "no project")
    for url in (f"/api/projects/{pid}/views", f"/api/projects/{pid}/views/0/photo"):
        assert anon.get(url).json()["detail"].startswith(f"no project '{pid}'"), url
    form = {"licence": "CC-BY-4.0", "photos": True}
    assert c["alice"].put(f"/api/projects/{pid}/publication", json=form).json()["photos"] is True
    for url in (f"/api/projects/{pid}/views", f"/api/projects/{pid}/views/0/photo"):
        r = anon.get(url)
        assert r.status_code == 404 and "no project" not in r.json()["detail"], (url, r.text)
    assert "the photos of the capture" in anon.get(f"/p/{pid}").text
    assert c["alice"].delete(f"/api/projects/{pid}/publish").status_code == 200
    assert [anon.get(u).status_code for u in public] == [404] * 5  # the very next request
    assert c["vic"].get(f"/p/{pid}").status_code == 200  # a member still previews it


def test_every_route_has_a_level_and_every_write_refuses_anonymous_calls(team):
    app, c, pid = team
    routes = app_routes(app)
    assert [r for r in routes if r not in POLICY] == []
    assert [k for k in POLICY if k not in routes] == []  # no stale entries either
    c["alice"].put(f"/api/projects/{pid}/publication", json={"licence": "CC-BY-4.0"})
    c["alice"].post(f"/api/projects/{pid}/publish")  # published: writes must stay closed even so
    anon = TestClient(app)
    open_writes = {("POST", "/api/login"), ("POST", "/api/logout"), ("POST", "/api/setup")}
    checked = 0
    for method, path in routes:
        if method in ("GET", "WS") or (method, path) in open_writes:
            continue
        url = re.sub(r"\{pid\}", pid, path)
        url = re.sub(r"\{\w+\}", "0123456789abcdef", url)
        r = anon.request(method, url, json={})
        assert r.status_code == 401, (method, url, r.status_code)
        checked += 1
    # projects 3, members 1, uploads 1, annotations 3, jobs 4, measurements 2, scale 2, publication and
    # publish 3, tours 3, API token 1, password 1, accounts 3 (add, change, delete)
    assert checked == 27
    assert {POLICY[k] for k in open_writes} == {"anyone"}


def test_the_route_table_in_docs_is_the_apps(team):
    from server_helpers import REPO

    from heritage_nerf.server.route_table import documented_table, table

    assert documented_table(REPO / "docs" / "server.md") == table(team[0]), (
        "docs/server.md's routes table is stale: run python -m heritage_nerf.server.route_table docs/server.md")


def test_proxy_settings(tmp_path):
    """--public-url: links and the oEmbed host are the public ones, the cookie is Secure, and a
    write from the public origin passes the same-origin check."""
    from heritage_nerf.server.config import ConfigError

    cfg = ServerConfig(data_dir=tmp_path / "data", public_url="https://models.example.org/",
                       trusted_proxies=["127.0.0.1", "10.0.0.0/8"])
    app = create_app(cfg)
    app.state.platform.accounts.add("alice", PASSWORDS["alice"], "editor")
    pub = {"Origin": "https://models.example.org"}
    c = TestClient(app, base_url="http://127.0.0.1:8000", headers=pub)
    r = c.post("/api/login", data={"name": "alice", "password": PASSWORDS["alice"]}, follow_redirects=False)
    assert "secure" in r.headers["set-cookie"].lower()
    c.cookies.set("hnerf_session", r.cookies["hnerf_session"])  # httpx keeps Secure cookies for https only
    pid = c.post("/api/projects", json={"title": "Bell"}).json()["id"]
    c.put(f"/api/projects/{pid}/publication", json={"licence": "CC-BY-4.0"})
    links = c.post(f"/api/projects/{pid}/publish").json()["links"]
    assert links["public"] == f"https://models.example.org/p/{pid}"
    anon = TestClient(app, base_url="http://127.0.0.1:8000")
    r = anon.get(f"/oembed?url=https://models.example.org/p/{pid}").json()
    assert f'src="https://models.example.org/embed/{pid}/?ui=0&amp;embed=1"' in r["html"]
    assert anon.get(f"/oembed?url=http://127.0.0.1:8000/p/{pid}").status_code == 404  # the proxy's view
    for bad in ({"public_url": "models.example.org"}, {"public_url": "https://x.org/sub"},
                {"trusted_proxies": ["proxy.local"]}):
        with pytest.raises(ConfigError):
            ServerConfig(data_dir=tmp_path / "d2", **bad).check()


def test_first_run_account_only_from_this_machine_and_only_once(tmp_path):
    app = create_app(ServerConfig(data_dir=tmp_path / "data"))
    form = {"name": "first", "password": "first-password"}
    lo = {"base_url": "http://127.0.0.1:8000", "headers": {"Origin": "http://127.0.0.1:8000"}}  # no accounts yet: open
    proxied = TestClient(app, client=("127.0.0.1", 40000), base_url=lo["base_url"],
                         headers={**lo["headers"], "X-Forwarded-For": "203.0.113.9"})
    assert "First run" not in proxied.get("/login").text
    assert proxied.post("/api/setup", data=form).status_code == 403  # through a proxy everyone looks local
    assert TestClient(app, client=("192.0.2.7", 40000), **lo).post("/api/setup", data=form).status_code == 403
    local = TestClient(app, client=("127.0.0.1", 40000), **lo)
    assert "First run" in local.get("/login").text
    r = local.post("/api/setup", data=form, follow_redirects=False)
    assert r.status_code == 303 and "hnerf_session=" in r.headers["set-cookie"]
    assert local.get("/api/me").json() == {"kind": "account", "name": "first", "role": "admin", "accounts": True}
    again = TestClient(app, client=("127.0.0.1", 40001), **lo)
    assert again.post("/api/setup", data={"name": "second", "password": "second-password"}).status_code == 403
    assert "First run" not in again.get("/login").text and again.get("/api/projects").status_code == 401
    # with a --token, only a caller holding it may make the first account
    app = create_app(ServerConfig(data_dir=tmp_path / "data2", token="the-token"))
    local = TestClient(app, client=("127.0.0.1", 40000), headers=SAME)
    assert local.post("/api/setup", data=form).status_code == 403
    r = local.post("/api/setup", data=form, headers={"Authorization": "Bearer the-token"}, follow_redirects=False)
    assert r.status_code == 303
