"""Account self-service and administration (issue 30's follow-up) on the real app in this process:
changing one's password, an admin changing roles, resetting passwords and deleting accounts, the
refusals that keep the platform runnable (the last admin, a project's only owner), the caller's
role on the projects the app loads, and ``hnerf users password|remove`` as a subprocess."""

from __future__ import annotations

import subprocess
import sys
import threading

import pytest
from fastapi.testclient import TestClient

from heritage_nerf.server.accounts import AccountConflict, Accounts
from heritage_nerf.server.app import create_app
from heritage_nerf.server.config import ServerConfig
from heritage_nerf.server.storage import Store

HOST = "http://testserver"
SAME = {"Origin": HOST}  # cookie writes need this server's Origin (test_accounts.py)
PASSWORDS = {"root": "root-password", "alice": "alice-password", "bob": "bob-password", "vic": "vic-password"}


def _login(app, name: str, password: str | None = None) -> TestClient:
    c = TestClient(app, headers=SAME)
    r = c.post("/api/login", data={"name": name, "password": password or PASSWORDS[name]}, follow_redirects=False)
    assert r.status_code == 303, r.text
    return c


def _login_status(app, name: str, password: str) -> int:
    r = TestClient(app, headers=SAME).post("/api/login", data={"name": name, "password": password},
                                           follow_redirects=False)
    return r.status_code


@pytest.fixture()
def staff(tmp_path):
    """An app with root (admin), alice and bob (editors), vic (viewer), each logged in once, and
    alice's project "Bell" on which bob is an editor and vic a viewer; ``ids``: name -> account id."""
    app = create_app(ServerConfig(data_dir=tmp_path / "data"))
    acc = app.state.platform.accounts
    ids = {name: acc.add(name, PASSWORDS[name], role)["id"]
           for name, role in (("root", "admin"), ("alice", "editor"), ("bob", "editor"), ("vic", "viewer"))}
    with TestClient(app) as _:  # runs the lifespan once
        pass
    c = {name: _login(app, name) for name in PASSWORDS}
    pid = c["alice"].post("/api/projects", json={"title": "Bell"}).json()["id"]
    for name, role in (("vic", "viewer"), ("bob", "editor")):
        assert c["alice"].put(f"/api/projects/{pid}/members", json={"name": name, "role": role}).status_code == 200
    return app, c, ids, pid


def test_changing_ones_password_ends_the_other_logins_and_keeps_this_one(staff):
    app, c, _, _ = staff
    other = _login(app, "alice")  # alice on a second browser
    token = c["alice"].post("/api/me/token").json()["token"]
    r = c["alice"].put("/api/me/password", json={"current": "not-my-password", "new": "alice-new-password"})
    assert r.status_code == 403 and r.json()["detail"].startswith("the current password is wrong")
    r = c["alice"].put("/api/me/password", json={"current": PASSWORDS["alice"], "new": "short"})
    assert r.status_code == 422 and "at least 8 characters" in r.json()["detail"]
    assert other.get("/api/me").status_code == 200  # neither refusal changed anything
    r = c["alice"].put("/api/me/password", json={"current": PASSWORDS["alice"], "new": "alice-new-password"})
    assert r.json() == {"changed": True, "sessions_ended": 1}
    assert c["alice"].get("/api/me").json()["name"] == "alice"  # this browser stays logged in
    assert other.get("/api/me").status_code == 401  # the other login ended at its next request
    assert _login_status(app, "alice", PASSWORDS["alice"]) == 401
    assert _login_status(app, "alice", "alice-new-password") == 303
    # the API token is not a login: it is replaced with "New API token", not by the password
    assert TestClient(app, headers={"Authorization": f"Bearer {token}"}).get("/api/me").json()["name"] == "alice"
    # a cookie write from another site is refused before the password is even looked at
    raw = TestClient(app, cookies={"hnerf_session": c["alice"].cookies.get("hnerf_session")},
                     headers={"Origin": "http://evil.example"})
    r = raw.put("/api/me/password", json={"current": "alice-new-password", "new": "evil-password"})
    assert r.status_code == 403 and "another site" in r.json()["detail"]
    assert _login_status(app, "alice", "alice-new-password") == 303


def test_wrong_current_passwords_count_as_failed_logins(staff):
    app, c, _, _ = staff
    codes = [c["bob"].put("/api/me/password", json={"current": f"guess-{i}", "new": "bob-new-password"}).status_code
             for i in range(11)]
    assert codes == [403] * 10 + [429]  # a stolen session is no fast way to guess the password
    r = c["bob"].put("/api/me/password", json={"current": PASSWORDS["bob"], "new": "bob-new-password"})
    assert r.status_code == 429 and "Retry-After" in r.headers
    assert _login_status(app, "bob", PASSWORDS["bob"]) == 429  # the same limit as the login's


def test_only_accounts_have_a_password(tmp_path):
    app = create_app(ServerConfig(data_dir=tmp_path / "data", token="the-token"))
    script = TestClient(app, headers={"Authorization": "Bearer the-token"})
    r = script.put("/api/me/password", json={"current": "x", "new": "something-long"})
    assert r.status_code == 409 and "only accounts have passwords" in r.json()["detail"]
    opened = TestClient(create_app(ServerConfig(data_dir=tmp_path / "open")), base_url="http://127.0.0.1:8000")
    assert opened.put("/api/me/password", json={"current": "x", "new": "something-long"}).status_code == 409


def test_only_admins_change_roles_reset_passwords_and_delete(staff):
    app, c, ids, _ = staff
    for who in ("alice", "vic"):
        for method, body in (("PUT", {"role": "viewer"}), ("PUT", {"password": "taken-over-pw"}), ("DELETE", None)):
            r = c[who].request(method, f"/api/users/{ids['bob']}", json=body)
            assert r.status_code == 403 and r.json()["detail"] == (
                f"account {who!r} is not an admin: only admins manage accounts"), (who, method, body)
    assert _login_status(app, "bob", PASSWORDS["bob"]) == 303  # an editor cannot change another's password
    assert c["bob"].get("/api/me").json()["role"] == "editor"
    # the admin: a role, then a password reset (the account's logins end)
    r = c["root"].put(f"/api/users/{ids['bob']}", json={"role": "viewer"})
    assert r.status_code == 200 and r.json()["role"] == "viewer" and "pw_hash" not in r.json()
    r = c["bob"].post("/api/projects", json={"title": "x"})
    assert r.status_code == 403 and "is a viewer" in r.json()["detail"]  # at bob's very next request
    for body, code, words in (({"role": "boss"}, 422, "give one of admin, editor, viewer"),
                              ({}, 422, "give the account's new 'role'"),
                              ({"password": "short", "role": "editor"}, 422, "at least 8 characters")):
        r = c["root"].put(f"/api/users/{ids['bob']}", json=body)
        assert r.status_code == code and words in r.json()["detail"], (body, r.text)
    assert c["bob"].get("/api/me").json()["role"] == "viewer"  # a refused change changes nothing, not half
    r = c["root"].put(f"/api/users/{ids['bob']}", json={"password": "reset-by-root"})
    assert r.status_code == 200
    assert c["bob"].get("/api/me").status_code == 401
    assert _login_status(app, "bob", PASSWORDS["bob"]) == 401 and _login_status(app, "bob", "reset-by-root") == 303
    for method in ("PUT", "DELETE"):
        r = c["root"].request(method, "/api/users/0123456789abcdef", json={"role": "viewer"})
        assert r.status_code == 404 and "GET /api/users" in r.json()["detail"]


def test_the_last_admin_is_never_demoted_or_deleted(staff):
    app, c, ids, _ = staff
    for method, body in (("PUT", {"role": "editor"}), ("DELETE", None)):
        r = c["root"].request(method, f"/api/users/{ids['root']}", json=body)
        assert r.status_code == 409 and r.json()["detail"].startswith(
            "account 'root' is the last admin: make another account admin first"), r.text
    assert c["root"].get("/api/me").json()["role"] == "admin"
    assert c["root"].put(f"/api/users/{ids['vic']}", json={"role": "admin"}).status_code == 200
    assert c["root"].put(f"/api/users/{ids['root']}", json={"role": "editor"}).json()["role"] == "editor"
    assert c["root"].get("/api/users").status_code == 403  # no longer an admin, at the next request
    assert c["vic"].delete(f"/api/users/{ids['root']}").json() == {"deleted": ids["root"], "name": "root"}
    assert c["vic"].put(f"/api/users/{ids['vic']}", json={"role": "viewer"}).status_code == 409


def test_two_admins_demoting_each_other_at_once_leave_one(tmp_path):
    acc = Accounts(Store(tmp_path / "data"))
    for round_ in range(6):
        a, b = (acc.add(f"{n}{round_}", "long-enough", "admin")["id"] for n in ("a", "b"))
        for other in acc.users():  # only these two are admins this round
            if other["id"] not in (a, b) and other["role"] == "admin":
                acc.set_role(other["id"], "viewer")
        gate, outcome = threading.Barrier(2), []

        def demote(uid):
            gate.wait()
            try:
                acc.set_role(uid, "viewer")
                outcome.append("done")
            except AccountConflict:
                outcome.append("refused")

        threads = [threading.Thread(target=demote, args=(u,)) for u in (b, a)]  # each demotes the other
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert sorted(outcome) == ["done", "refused"]
        assert [u["role"] for u in acc.users() if u["id"] in (a, b)].count("admin") == 1


def test_the_only_owner_of_a_project_is_not_deleted_until_another_owns_it(staff):
    app, c, ids, pid = staff
    r = c["root"].delete(f"/api/users/{ids['alice']}")
    assert r.status_code == 409 and r.json()["detail"] == (
        "account 'alice' is the only owner of 1 project ('Bell'): make another account owner of it first (the "
        "project's People panel, or PUT /api/projects/{id}/members), or delete it")
    draft = c["alice"].post("/api/projects", json={"title": "Draft"}).json()["id"]
    r = c["root"].delete(f"/api/users/{ids['alice']}")
    assert r.status_code == 409 and "the only owner of 2 projects ('Bell', 'Draft')" in r.json()["detail"]
    assert c["alice"].get("/api/me").status_code == 200  # refused: nothing of hers went
    assert c["alice"].put(f"/api/projects/{pid}/members", json={"name": "bob", "role": "owner"}).status_code == 200
    assert c["alice"].delete(f"/api/projects/{draft}").status_code == 200
    assert c["root"].delete(f"/api/users/{ids['alice']}").status_code == 200
    assert c["bob"].get(f"/api/projects/{pid}/members").json()["members"] == [
        {"id": ids["bob"], "name": "bob", "role": "owner"}, {"id": ids["vic"], "name": "vic", "role": "viewer"}]


def test_a_deleted_accounts_cookie_and_token_stop_at_the_next_request(staff):
    app, c, ids, pid = staff
    token = c["bob"].post("/api/me/token").json()["token"]
    script = TestClient(app, headers={"Authorization": f"Bearer {token}"})
    assert script.get(f"/api/projects/{pid}").status_code == 200
    assert c["root"].delete(f"/api/users/{ids['bob']}").json() == {"deleted": ids["bob"], "name": "bob"}
    assert c["bob"].get("/api/me").status_code == 401
    assert script.get(f"/api/projects/{pid}").status_code == 401
    assert script.put(f"/api/projects/{pid}", json={"title": "still here?"}).status_code == 401
    assert _login_status(app, "bob", PASSWORDS["bob"]) == 401
    assert "bob" not in [u["name"] for u in c["root"].get("/api/users").json()]
    assert "bob" not in [m["name"] for m in c["alice"].get(f"/api/projects/{pid}/members").json()["members"]]
    store = app.state.platform.store
    assert store._one("SELECT COUNT(*) AS n FROM sessions WHERE user_id = ?", (ids["bob"],))["n"] == 0
    # the name is free again, and a new bob has none of the old one's roles
    assert c["root"].post("/api/users", json={"name": "bob", "password": "new-bob-password"}).status_code == 200
    assert _login(app, "bob", "new-bob-password").get(f"/api/projects/{pid}").status_code == 404


def test_the_projects_the_app_loads_carry_the_callers_role(staff):
    app, c, _, pid = staff
    for name, role in (("alice", "owner"), ("bob", "editor"), ("vic", "viewer"), ("root", "owner")):
        assert c[name].get(f"/api/projects/{pid}").json()["you"] == role, name
        assert [(p["id"], p["you"]) for p in c[name].get("/api/projects").json()] == [(pid, role)], name
    opened = TestClient(create_app(ServerConfig(data_dir=app.state.platform.cfg.data_dir.parent / "open")),
                        base_url="http://127.0.0.1:8000")
    own = opened.post("/api/projects", json={"title": "x"}).json()["id"]
    assert opened.get(f"/api/projects/{own}").json()["you"] == "owner"  # a single-user server: everything


def _users(data, *args: str, stdin: str = "") -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "heritage_nerf.cli.main", "users", "--data-dir", str(data), *args],
                          input=stdin, capture_output=True, text=True, timeout=120)


def test_cli_password_and_remove_refuse_as_the_api_does(tmp_path):
    data = tmp_path / "data"
    Store(data)
    for name, role in (("root", "admin"), ("alice", "editor")):
        r = _users(data, "add", name, "--role", role, "--password-stdin", stdin=PASSWORDS[name] + "\n")
        assert r.returncode == 0, r.stderr
    app = create_app(ServerConfig(data_dir=data))  # the server's view of the same data dir
    alice = _login(app, "alice")
    pid = alice.post("/api/projects", json={"title": "Bell"}).json()["id"]

    r = _users(data, "password", "alice", "--password-stdin", stdin="short\n")
    assert r.returncode == 2 and "at least 8 characters" in r.stderr
    assert alice.get("/api/me").status_code == 200
    r = _users(data, "password", "alice", "--password-stdin", stdin="alice-new-password\n")
    assert r.returncode == 0 and "1 login ended" in r.stdout, r.stdout + r.stderr
    assert alice.get("/api/me").status_code == 401  # a reset ends every login, at its next request
    assert _login_status(app, "alice", PASSWORDS["alice"]) == 401
    alice = _login(app, "alice", "alice-new-password")

    r = _users(data, "remove", "alice")
    assert r.returncode == 2 and "the only owner of 1 project ('Bell')" in r.stderr, r.stderr
    for args in (("remove", "root"), ("role", "root", "viewer")):
        r = _users(data, *args)
        assert r.returncode == 2 and "is the last admin" in r.stderr, (args, r.stderr)
    r = _users(data, "remove", "nobody")
    assert r.returncode == 2 and "no account 'nobody'" in r.stderr
    assert alice.delete(f"/api/projects/{pid}").status_code == 200
    r = _users(data, "remove", "alice")
    assert r.returncode == 0 and "account alice removed" in r.stdout, r.stderr
    assert alice.get("/api/me").status_code == 401
    assert _users(data, "list").stdout.split() == ["root", "admin"]


def test_two_first_run_forms_sent_at_once_make_one_admin(tmp_path):
    """Both pass the form's 'no account yet' check before either writes: the insert's own write
    transaction checks again, so exactly one account is made and the other is told why."""
    import threading

    from heritage_nerf.server.accounts import AccountConflict, Accounts
    from heritage_nerf.server.storage import Store

    acc = Accounts(Store(tmp_path / "data"))
    assert not acc.any()  # what setup_allowed saw for both
    start, results = threading.Barrier(2), {}

    def first_run(name):
        start.wait()
        try:
            results[name] = acc.add(name, f"{name}-password", "admin", only_if_first=True)["name"]
        except AccountConflict as e:
            results[name] = str(e)

    threads = [threading.Thread(target=first_run, args=(n,)) for n in ("ann", "bob")]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert [u["name"] for u in acc.users()] in (["ann"], ["bob"])
    made = [v for v in results.values() if v in ("ann", "bob")]
    refused = [v for v in results.values() if "used up" in v]
    assert len(made) == 1 and len(refused) == 1, results
