"""The web app in a real browser against a real ``hnerf serve`` (no worker), always on and short:
the pages load at 1280 x 800 and on a narrow window, the projects page creates and edits a project,
the upload page shows the server's own message beside a non-image and a truncated JPEG (and
"uploaded" beside a good photo), and the empty states (a viewer with no model, an unknown job)
say what to do. Screenshots go to tests/app/screenshots (printed)."""

from __future__ import annotations

import io

import numpy as np
from app_helpers import new_page
from PIL import Image


def _jpeg(size=(96, 64)) -> bytes:
    rng = np.random.default_rng(0)
    buf = io.BytesIO()
    Image.fromarray(rng.integers(0, 255, (size[1], size[0], 3), np.uint8)).save(buf, "JPEG")
    return buf.getvalue()


def _server_message(srv, name: str, data: bytes) -> str:
    """What the API itself answers for this file (the page must show exactly that)."""
    with srv.client() as c:
        pid = c.post("/api/projects", json={"title": "probe"}).json()["id"]
        r = c.post(f"/api/projects/{pid}/uploads", files=[("files", (name, data, "application/octet-stream"))])
        c.delete(f"/api/projects/{pid}")
    assert r.status_code in (413, 415, 422), r.text
    return r.json()["detail"]


def test_projects_upload_errors_and_empty_states(browser, app_server, shots, tmp_path):
    good = _jpeg()
    files = {"notes.txt": b"these are field notes, not a photo\n", "broken.jpg": good[: len(good) // 2],
             "photo.jpg": good}
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    expected = {n: _server_message(app_server, n, files[n]) for n in ("notes.txt", "broken.jpg")}

    page = new_page(browser, app_server.url + "/")
    page.get_by_role("heading", name="Projects").wait_for()
    assert page.evaluate("document.activeElement.tagName") == "H1"  # focus starts at the page heading
    page.get_by_text("No projects yet").wait_for()
    page.screenshot(path=shots / "projects-empty.png")

    page.get_by_role("navigation").get_by_role("link", name="New project").click()
    page.get_by_role("heading", name="New project").wait_for()
    page.get_by_label("Title", exact=True).fill("Stone lion")
    page.get_by_label("Place").fill("Old town gate")
    page.get_by_label("Licence / rights").fill("CC-BY-4.0")
    page.screenshot(path=shots / "project-new.png")
    page.get_by_role("button", name="Create project").click()
    page.get_by_role("heading", name="Upload and process").wait_for()
    pid = page.evaluate("location.hash").split("/")[2]

    page.set_input_files("#file-picker", [str(tmp_path / n) for n in files])
    for name, message in expected.items():
        msg = page.locator(f'li[data-name="{name}"] .upload-message.error-text')
        msg.wait_for(timeout=30_000)
        assert msg.inner_text() == message, (name, msg.inner_text(), message)
    page.locator('li[data-name="photo.jpg"].upload-done').wait_for(timeout=30_000)
    page.locator('[data-uploaded="1"]').wait_for()
    assert page.get_by_role("button", name="Process").is_enabled()
    page.screenshot(path=shots / "upload-errors.png")
    with app_server.client() as c:
        assert len(c.get(f"/api/projects/{pid}/uploads").json()["files"]) == 1  # only the good one is kept

    # edit the metadata on the project page; it is there after a reload
    page.goto(f"{app_server.url}/#/projects/{pid}")
    page.get_by_role("heading", name="Stone lion").wait_for()
    page.get_by_label("Community / bearers").fill("the town's masons")
    page.get_by_role("button", name="Save metadata").click()
    page.get_by_text("Saved.").wait_for()
    page.reload()
    page.get_by_role("heading", name="Stone lion").wait_for()
    assert page.get_by_label("Community / bearers").input_value() == "the town's masons"
    page.screenshot(path=shots / "project.png")

    # the list shows it; the viewer of a project with no model says what to do; an unknown job too
    page.goto(app_server.url + "/#/")
    page.get_by_role("link", name="Stone lion").wait_for()
    page.wait_for_function("() => document.querySelector('img.thumb')?.naturalWidth > 0")  # the first photo
    page.screenshot(path=shots / "projects.png")
    with app_server.client() as c:
        uid = c.get(f"/api/projects/{pid}/uploads").json()["files"][0]["id"]
        r = c.get(f"/api/projects/{pid}/uploads/{uid}/thumbnail", params={"size": 48})
        assert r.headers["content-type"] == "image/jpeg" and max(Image.open(io.BytesIO(r.content)).size) == 48
        assert c.get(f"/api/projects/{pid}/uploads/0123456789abcdef/thumbnail").status_code == 404
        r = c.get(f"/api/projects/{pid}/scene")
        assert r.status_code == 404 and "process" in r.json()["detail"]  # nothing processed yet
    page.goto(f"{app_server.url}/#/projects/{pid}/viewer")
    page.get_by_text("This project has no model yet").wait_for()
    page.goto(f"{app_server.url}/#/jobs/0000000000000000")
    page.get_by_role("alert").get_by_text("no job").wait_for()
    # a narrow window: the layout reflows without a horizontal scroll bar
    page.set_viewport_size({"width": 420, "height": 800})
    page.goto(f"{app_server.url}/#/projects/{pid}/upload")
    page.get_by_role("heading", name="Upload and process").wait_for()
    assert page.evaluate("document.documentElement.scrollWidth <= window.innerWidth + 1")
    assert not page.errors, page.errors
    page.close()


def test_no_webgl2_says_so(browser, app_server):
    with app_server.client() as c:
        pid = c.post("/api/projects", json={"title": "no gl"}).json()["id"]
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.add_init_script("""const get = HTMLCanvasElement.prototype.getContext;
        HTMLCanvasElement.prototype.getContext = function (kind, ...rest) {
          return kind === 'webgl2' ? null : get.call(this, kind, ...rest); };""")
    page.goto(f"{app_server.url}/#/projects/{pid}/viewer")
    page.get_by_role("alert").get_by_text("no WebGL 2").wait_for()
    page.close()
