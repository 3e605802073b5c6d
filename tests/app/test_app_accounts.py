"""The app's account pages and role-aware project pages, in Chromium against a real ``hnerf serve``
with accounts (made with ``hnerf users`` before it starts, as docs/deploy.md says):

- an admin adds an account on the Accounts page (a refusal shows the server's sentence), and that
  account logs in with it and sees no admin link;
- a viewer of a project sees no delete, upload, edit, publish or role controls -- and measures in
  the viewer; an editor sees the edit controls but not the owner's;
- a password changed on the Account page: the old one no longer logs in, the new one does, and
  the account's other browser is logged out; a new API token is shown once and works.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from app_helpers import new_page
from playwright.sync_api import expect
from server_helpers import Server

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "web"))

from strip_asset import EYE, FOV, look_down, make_strip_asset, to_pixel_in  # noqa: E402

from heritage_nerf.server.storage import Store  # noqa: E402

PASSWORDS = {"root": "root-password", "alice": "alice-password", "bob": "bob-password", "vic": "vic-password",
             "carol": "carol-password"}
ROLES = {"root": "admin", "alice": "editor", "bob": "editor", "vic": "viewer", "carol": "editor"}


def _users(data: Path, *args: str, stdin: str = "") -> str:
    r = subprocess.run([sys.executable, "-m", "heritage_nerf.cli.main", "users", "--data-dir", str(data), *args],
                       input=stdin, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The server, and alice's project "Bell" (the strip as its model) where bob is an editor and
    vic a viewer; yields ``(server, pid)``."""
    root = tmp_path_factory.mktemp("accounts-app")
    data = root / "data"
    Store(data)
    for name, role in ROLES.items():
        _users(data, "add", name, "--role", role, "--password-stdin", stdin=PASSWORDS[name] + "\n")
    srv = Server(data, workers=0)
    srv.bearer = _users(data, "token", "alice")
    srv.start()
    try:
        c = srv.client()
        pid = c.post("/api/projects", json={"title": "Bell", "creator": "Parish of St Mary"}).json()["id"]
        make_strip_asset(root / "asset", evidence=False)
        shutil.copytree(root / "asset", data / f"projects/{pid}/asset")
        Store(data).add_artifact(pid, "job-test", "asset", f"projects/{pid}/asset")
        for name, role in (("bob", "editor"), ("vic", "viewer")):
            assert c.put(f"/api/projects/{pid}/members", json={"name": name, "role": role}).status_code == 200
        yield srv, pid
    finally:
        srv.stop()


def _login(browser, base: str, name: str, password: str | None = None):
    page = new_page(browser, f"{base}/login")  # a page of its own browser context: its own cookies
    page.fill("input[name=name]", name)
    page.fill("input[name=password]", password or PASSWORDS[name])
    page.click("text=Log in")
    page.wait_for_load_state()
    assert page.url == f"{base}/", (page.url, page.content()[:500])
    expect(page.locator("a.account-link")).to_have_text(f"{name} ({ROLES.get(name, 'viewer')})")
    return page


def test_an_admin_adds_an_account_that_then_logs_in(browser, site, shots):
    srv, _ = site
    admin = _login(browser, srv.url, "root")
    admin.click("a.accounts-link")
    expect(admin.locator(".account-row")).to_have_count(len(ROLES))
    form = admin.locator("form.account-add")
    form.locator("input[name=account-name]").fill("maria")
    form.locator("input[name=account-password]").fill("short")
    form.get_by_role("button", name="Add account").click()
    expect(form.locator("[role=alert]")).to_contain_text("at least 8 characters")  # the server's sentence
    form.locator("input[name=account-password]").fill("maria-password")
    form.locator("select[name=account-role]").select_option("viewer")
    form.get_by_role("button", name="Add account").click()
    expect(admin.locator(".accounts-notice")).to_have_text("Account maria (viewer) added: it can log in now.")
    expect(admin.locator(".account-row[data-name=maria] .account-row-role")).to_have_value("viewer")
    # the last admin cannot be demoted: the refusal is shown, and the select shows the stored role again
    admin.get_by_label("Role of root").select_option("editor")
    expect(admin.locator(".accounts-page [role=alert]").first).to_contain_text("'root' is the last admin")
    expect(admin.get_by_label("Role of root")).to_have_value("admin")
    admin.screenshot(path=shots / "accounts.png")
    assert admin.errors == [], admin.errors
    admin.close()

    maria = _login(browser, srv.url, "maria", "maria-password")
    expect(maria.locator("a.accounts-link")).to_have_count(0)  # not an admin: no Accounts link
    expect(maria.get_by_role("link", name="New project")).to_have_count(0)  # a viewer creates nothing
    maria.goto(f"{srv.url}/#/accounts")  # typed in anyway: the server's 403 sentence
    expect(maria.locator("[role=alert]").first).to_contain_text("'maria' is not an admin")
    maria.close()


def test_a_viewer_sees_no_changing_controls_and_measures(browser, site, shots):
    srv, pid = site
    vic = _login(browser, srv.url, "vic")
    vic.goto(f"{srv.url}/#/projects/{pid}")
    expect(vic.locator(".role-note")).to_have_text("You can view and measure this project (viewer).")
    expect(vic.locator(".people")).to_contain_text("Your role here: viewer")  # the People block has loaded
    for selector in ("button.delete-project", "a.upload-link", "form.meta-form", "select.licence",
                     "button.unpublish", "text=Give the role", "text=Publish the photos too"):
        assert vic.locator(selector).count() == 0, selector
    expect(vic.locator(".meta-view")).to_contain_text("Parish of St Mary")  # the metadata, as text
    vic.screenshot(path=shots / "project-viewer-role.png")
    vic.goto(f"{srv.url}/#/projects/{pid}/upload")
    expect(vic.locator(".role-note")).to_contain_text("Only its editors and owners upload and process.")
    assert vic.locator("#file-picker").count() == 0 and vic.locator("form.process").count() == 0

    # the viewer: no annotating, scale, video or tour authoring -- but measuring, and saving it
    vic.goto(f"{srv.url}/#/projects/{pid}/viewer")
    vic.wait_for_selector(".viewer-box[data-ready='1']", timeout=60_000)
    vic.wait_for_selector(".measure-tool .hv-measure")
    for name in ("Place a hotspot", "Pick two points", "Set scale", "Render video"):
        assert vic.get_by_role("button", name=name).count() == 0, name
    assert vic.locator(".tour-save").count() == 0
    vic.evaluate("([c, f]) => window.hnerfApp.viewer.viewer.setCamera({c2w: c, fovY: f})", [look_down(EYE), FOV])
    rect = vic.locator(".viewer-box canvas").bounding_box()
    vic.get_by_role("button", name="Measure", exact=True).click()
    vic.mouse.click(*to_pixel_in(rect, -0.8, -0.3))
    vic.mouse.click(*to_pixel_in(rect, 0.9, 0.2))
    vic.get_by_label("Label").fill("by the viewer")
    vic.get_by_role("button", name="Save measurement").click()
    expect(vic.locator(".measure-item .measure-text")).to_contain_text("by the viewer: distance")
    assert vic.get_by_role("button", name="Delete measurement by the viewer").count() == 0  # deleting is an editor's
    saved = srv.client().get(f"/api/projects/{pid}/measurements").json()
    assert [m["label"] for m in saved] == ["by the viewer"]
    assert vic.errors == [], vic.errors
    vic.close()

    # an editor: the edit controls, not the owner's
    bob = _login(browser, srv.url, "bob")
    bob.goto(f"{srv.url}/#/projects/{pid}")
    expect(bob.locator(".role-note")).to_contain_text("You can change this project (editor)")
    expect(bob.locator(".people")).to_contain_text("Your role here: editor")
    assert bob.locator("form.meta-form").count() == 1 and bob.locator("a.upload-link").count() == 1
    assert bob.locator("select.licence").count() == 1
    assert bob.locator("button.delete-project").count() == 0 and bob.locator("text=Give the role").count() == 0
    bob.goto(f"{srv.url}/#/projects/{pid}/viewer")
    bob.wait_for_selector(".viewer-box[data-ready='1']", timeout=60_000)
    expect(bob.get_by_role("button", name="Delete measurement by the viewer")).to_have_count(1)
    assert bob.errors == [], bob.errors
    bob.close()


def test_a_password_changed_on_the_account_page(browser, site, shots):
    srv, _ = site
    elsewhere = _login(browser, srv.url, "carol")  # carol's other browser
    page = _login(browser, srv.url, "carol")
    page.click("a.account-link")
    expect(page.locator(".account-name")).to_have_text("carol")
    expect(page.locator(".account-role")).to_have_text("editor")
    form = page.locator("form.password-form")
    form.locator("input[name=current-password]").fill("not-the-password")
    form.locator("input[name=new-password]").fill("carol-new-password")
    form.locator("input[name=new-password-again]").fill("carol-new-password")
    form.get_by_role("button", name="Change the password").click()
    expect(form.locator("[role=alert]")).to_contain_text("the current password is wrong")
    form.locator("input[name=current-password]").fill(PASSWORDS["carol"])
    form.get_by_role("button", name="Change the password").click()
    expect(form.locator(".password-done")).to_have_text(
        "Password changed. 1 other login of this account ended; this one goes on.")
    # a new API token: shown once, and it is carol's
    page.get_by_role("button", name="New API token").click()
    token = page.locator("code.api-token").inner_text()
    assert token.startswith("hn_") and "previous token no longer works" in page.locator(".token-box").inner_text()
    me = httpx.get(f"{srv.url}/api/me", headers={"Authorization": f"Bearer {token}"}).json()
    assert me["name"] == "carol"
    page.screenshot(path=shots / "account.png")
    assert page.evaluate("fetch('/api/me').then(r => r.status)") == 200  # this browser stays logged in
    assert elsewhere.evaluate("fetch('/api/me').then(r => r.status)") == 401  # the other one is logged out
    assert page.errors == [] and elsewhere.errors == [], (page.errors, elsewhere.errors)
    elsewhere.close()
    page.click("button.account-logout")
    page.wait_for_url(f"{srv.url}/login")
    page.close()

    old = new_page(browser, f"{srv.url}/login")
    old.fill("input[name=name]", "carol")
    old.fill("input[name=password]", PASSWORDS["carol"])
    old.click("text=Log in")
    old.wait_for_load_state()
    assert old.url != f"{srv.url}/" and "wrong account name or password" in old.content()
    old.close()
    _login(browser, srv.url, "carol", "carol-new-password").close()
