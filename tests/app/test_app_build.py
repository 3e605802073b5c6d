"""The built web app committed in src/heritage_nerf/server/static is the build of web/app as it
is now, and of the viewer core it embeds (the hash web/app/vite.config.mjs records in
build-info.json); its npm dependencies are exact versions locked by package-lock.json; and
``hnerf serve``'s app serves it at / without hiding the API."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
APP = REPO / "web" / "app"
STATIC = REPO / "src" / "heritage_nerf" / "server" / "static"
TOP = ["index.html", "package.json", "package-lock.json", "tsconfig.json", "vite.config.mjs"]


def source_hash() -> tuple[str, list[str]]:
    """Same as sourceHash() in web/app/vite.config.mjs (paths relative to web/app)."""
    paths = [APP / f for f in TOP] + [p for d in (APP / "src", APP.parent / "src") for p in d.rglob("*") if p.is_file()]
    files = sorted(Path(os.path.relpath(p, APP)).as_posix() for p in paths)
    h = hashlib.sha256()
    for f in files:
        h.update(f.encode())
        h.update(b"\0")
        h.update((APP / f).read_bytes())
        h.update(b"\0")
    return h.hexdigest(), files


def test_build_is_current():
    info = json.loads((STATIC / "build-info.json").read_text())
    digest, files = source_hash()
    assert info["files"] == files, "web/app or web/src has new or removed files: run 'npm run build' in web/app/"
    assert info["source_sha256"] == digest, "web/app or web/src changed since the build: 'npm run build' in web/app/"


def test_versions_are_pinned_and_locked():
    pkg = json.loads((APP / "package.json").read_text())
    lock = json.loads((APP / "package-lock.json").read_text())
    for name, version in {**pkg["dependencies"], **pkg["devDependencies"]}.items():
        assert version[0].isdigit(), f"{name} {version} is not an exact version"
        assert lock["packages"][f"node_modules/{name}"]["version"] == version
    assert {"react", "react-dom", "uplot", "three"} <= set(pkg["dependencies"])
    viewer = json.loads((REPO / "web" / "package.json").read_text())
    assert pkg["dependencies"]["three"] == viewer["dependencies"]["three"], "the app and the viewer: one three.js"


def test_built_files_are_small():
    total = sum(p.stat().st_size for p in STATIC.rglob("*") if p.is_file())
    assert total < 1_500_000, f"the built app is {total / 1e6:.2f} MB"


def test_served_at_root_beside_the_api(tmp_path):
    from fastapi.testclient import TestClient

    from heritage_nerf.server.app import create_app
    from heritage_nerf.server.config import ServerConfig

    with TestClient(create_app(ServerConfig(data_dir=tmp_path / "data")), base_url="http://localhost") as c:
        r = c.get("/")
        assert r.status_code == 200 and '<div id="root">' in r.text
        assert c.get("/assets/app.js").status_code == 200
        assert c.get("/api/health").json()["ok"] is True
        assert c.get("/api/projects").json() == []


def test_a_browser_without_the_token_is_sent_to_the_login_page(tmp_path):
    from fastapi.testclient import TestClient

    from heritage_nerf.server.app import create_app
    from heritage_nerf.server.config import ServerConfig

    with TestClient(create_app(ServerConfig(data_dir=tmp_path / "data", token="secret-token"))) as c:
        r = c.get("/", follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"] == "/login"
        assert c.get("/api/projects").status_code == 401  # the API still answers 401 with its message
        assert c.post("/api/login", data={"token": "secret-token"}, follow_redirects=False).status_code == 303
        assert '<div id="root">' in c.get("/").text  # the cookie now carries the token
