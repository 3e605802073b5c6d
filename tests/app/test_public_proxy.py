"""Issue 30's acceptance, end to end: ``hnerf serve`` with accounts behind a real reverse proxy on
loopback (Debian's nginx, and Caddy; scripts/ci_server_deps.sh installs them), the configuration
being docs/deploy.md's, opened by Chromium.

An anonymous browser opens a published model's public page and embed through the proxy and sees
the model drawn, and gets 404 for an unpublished project and 401 for write routes; a viewer
account cannot delete; an editor edits only its projects; unpublishing makes the public URLs 404
on the next request; the upload rate limit counts each client behind the proxy (clients on
127.0.0.2 and 127.0.0.3) and a client's own X-Forwarded-For changes nothing.
"""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np
import pytest
from app_helpers import new_page
from playwright.sync_api import expect
from server_helpers import Server, free_port

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "web"))

from strip_asset import make_strip_asset  # noqa: E402

from heritage_nerf.server.storage import Store  # noqa: E402

PASSWORDS = {"root": "root-password", "alice": "alice-password", "bob": "bob-password", "vic": "vic-password"}

NGINX = """worker_processes 1;
daemon off;
{user}pid {d}/nginx.pid;
error_log {d}/error.log;
events {{}}
http {{
  access_log off;
  client_body_temp_path {d}/body; proxy_temp_path {d}/proxy; fastcgi_temp_path {d}/fcgi;
  uwsgi_temp_path {d}/uwsgi; scgi_temp_path {d}/scgi;
  map $http_upgrade $connection_upgrade {{ default upgrade; '' close; }}
  server {{
    listen 127.0.0.1:{port};
    client_max_body_size 0;
    location / {{
      proxy_pass http://127.0.0.1:{upstream};
      proxy_http_version 1.1;
      proxy_set_header Host $http_host;
      proxy_set_header X-Forwarded-For $remote_addr;
      proxy_set_header X-Forwarded-Proto $scheme;
      proxy_set_header Upgrade $http_upgrade;
      proxy_set_header Connection $connection_upgrade;
      proxy_request_buffering off;
      proxy_buffering off;
      proxy_read_timeout 1h;
    }}
  }}
}}
"""
CADDY = """{{
  admin off
  auto_https off
  storage file_system {d}/caddy
}}
http://127.0.0.1:{port} {{
  reverse_proxy 127.0.0.1:{upstream}
}}
"""


def start_proxy(kind: str, d: Path, port: int, upstream: int) -> subprocess.Popen:
    """nginx or Caddy on 127.0.0.1:``port`` in front of the server on ``upstream`` (skips when absent)."""
    exe = shutil.which(kind) or (f"/usr/sbin/{kind}" if Path(f"/usr/sbin/{kind}").exists() else None)
    if exe is None:
        pytest.skip(f"{kind} is not installed (apt-get install {'nginx-light' if kind == 'nginx' else 'caddy'}, "
                    "or run scripts/ci_server_deps.sh)")
    d.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    if kind == "nginx":
        user = "user root;\n" if os.geteuid() == 0 else ""  # as root, workers would drop to nobody
        (d / "nginx.conf").write_text(NGINX.format(d=d, port=port, upstream=upstream, user=user))
        cmd = [exe, "-p", str(d), "-c", str(d / "nginx.conf"), "-e", str(d / "error.log")]
    else:
        (d / "Caddyfile").write_text(CADDY.format(d=d, port=port, upstream=upstream))
        env.update(HOME=str(d), XDG_DATA_HOME=str(d), XDG_CONFIG_HOME=str(d))
        cmd = [exe, "run", "--config", str(d / "Caddyfile"), "--adapter", "caddyfile"]
    proc = subprocess.Popen(cmd, stdout=open(d / "proxy.log", "a"), stderr=subprocess.STDOUT, env=env)
    for _ in range(100):
        try:
            httpx.get(f"http://127.0.0.1:{port}/login", timeout=2)
            return proc
        except httpx.HTTPError:
            if proc.poll() is not None:
                raise RuntimeError(f"{kind} exited: {(d / 'proxy.log').read_text()[-2000:]}")
            time.sleep(0.1)
    proc.kill()
    raise RuntimeError(f"{kind} did not come up")


def _users(data: Path, name: str, *args: str, stdin: str = "") -> str:
    r = subprocess.run([sys.executable, "-m", "heritage_nerf.cli.main", "users", "--data-dir", str(data), *args],
                       input=stdin, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


def _client(base: str, token: str = "", source: str | None = None) -> httpx.Client:
    transport = httpx.HTTPTransport(local_address=source) if source else None
    return httpx.Client(base_url=base, timeout=60, transport=transport,
                        headers={"Authorization": f"Bearer {token}"} if token else {})


def _login(browser, base: str, name: str):
    page = new_page(browser, f"{base}/login")
    page.fill("input[name=name]", name)
    page.fill("input[name=password]", PASSWORDS[name])
    page.click("text=Log in")
    page.wait_for_load_state()
    assert page.url == f"{base}/", (page.url, page.content()[:500])
    return page


def _status(page, method: str, url: str, body: dict | None = None) -> list:
    """``[status, detail]`` of a fetch made by the page itself (its cookie, its Origin)."""
    return page.evaluate("""async ([m, u, b]) => { const r = await fetch(u, {method: m,
        headers: b ? {'Content-Type': 'application/json'} : {}, body: b ? JSON.stringify(b) : undefined});
        return [r.status, (await r.json()).detail ?? null]; }""", [method, url, body])


def _drawn(page, frame=None) -> None:
    """The viewer finished loading and its canvas shows more than one colour (the model)."""
    from PIL import Image

    (frame or page).evaluate("window.heritageViewer.ready")
    page.wait_for_timeout(300)
    shot = np.asarray(Image.open(io.BytesIO(page.locator("canvas").first.screenshot() if frame is None
                                            else page.locator("iframe.viewer").screenshot())).convert("RGB"))
    assert shot.reshape(-1, 3).std(axis=0).max() > 5, "the viewer drew one flat colour: no model"


@pytest.mark.parametrize("kind", ["nginx", "caddy"])
def test_published_model_through_a_reverse_proxy(kind, browser, tmp_path):
    data = tmp_path / "data"
    Store(data)  # the data dir and database, so that accounts can be added before the server starts
    for name, role in (("root", "admin"), ("alice", "editor"), ("bob", "editor"), ("vic", "viewer")):
        _users(data, name, "add", name, "--role", role, "--password-stdin", stdin=PASSWORDS[name] + "\n")
    tokens = {n: _users(data, n, "token", n) for n in ("alice", "bob")}
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    srv = Server(data, workers=0, extra=["--public-url", base, "--trusted-proxy", "127.0.0.1",
                                         "--uploads-per-minute", "3"])
    srv.start()
    proxy = None
    try:
        proxy = start_proxy(kind, tmp_path / kind, port, srv.port)
        alice = _client(base, tokens["alice"])
        pub, hidden = (alice.post("/api/projects", json={"title": t, "creator": "Parish of St Mary"}).json()["id"]
                       for t in ("Bell", "Draft"))
        for pid in (pub, hidden):
            rel = f"projects/{pid}/asset"
            make_strip_asset(tmp_path / f"asset-{pid}")
            shutil.copytree(tmp_path / f"asset-{pid}", data / rel)
            Store(data).add_artifact(pid, f"job-{pid}", "asset", rel)  # one job each: a rerun replaces
        assert alice.put(f"/api/projects/{pub}/members", json={"name": "vic", "role": "viewer"}).status_code == 200
        assert alice.put(f"/api/projects/{pub}/publication", json={"licence": "CC-BY-4.0"}).status_code == 200
        links = alice.post(f"/api/projects/{pub}/publish").json()["links"]
        assert links["public"] == f"{base}/p/{pub}"  # the public URL, not the server's own port

        # anonymous: the public page and the embed, through the proxy, draw the model
        r = httpx.get(f"{base}/embed/{pub}/asset/manifest.json")
        assert r.status_code == 200, r.text
        page = new_page(browser, f"{base}/p/{pub}")
        assert page.locator("h1").inner_text() == "Bell"
        assert "CC BY 4.0" in page.locator(".licence").inner_text()
        frame = next(f for f in page.frames if f"/embed/{pub}/" in f.url)
        _drawn(page, frame)
        page.goto(f"{base}/embed/{pub}/?ui=0&embed=1")
        _drawn(page)
        assert page.errors == [], page.errors
        anon = _client(base)
        oe = anon.get("/oembed", params={"url": f"{base}/p/{pub}"}).json()
        assert f'src="{base}/embed/{pub}/?ui=0&amp;embed=1"' in oe["html"]
        for path in ("model.glb", "iiif/manifest.json", "metadata.jsonld", "paradata.json"):
            assert anon.get(f"/api/projects/{pub}/{path}").status_code == 200, path
        # ... an unpublished one is as if absent; writes and the rest of the project need a login
        for url in (f"/p/{hidden}", f"/embed/{hidden}/", f"/api/projects/{hidden}/model.glb"):
            assert page.goto(f"{base}{url}").status == 404, url
        page.goto(f"{base}/p/{pub}")
        for method, url in (("POST", "/api/projects"), ("DELETE", f"/api/projects/{pub}"),
                            ("PUT", f"/api/projects/{pub}"), ("POST", f"/api/projects/{pub}/jobs"),
                            ("DELETE", f"/api/projects/{pub}/publish"), ("GET", f"/api/projects/{pub}/uploads")):
            assert _status(page, method, url, {"title": "x"} if method in ("POST", "PUT") else None)[0] == 401, url
        page.close()

        # a viewer opens and cannot delete; an editor edits only its own projects
        vic = _login(browser, base, "vic")
        assert _status(vic, "GET", f"/api/projects/{pub}")[0] == 200
        line = {"kind": "distance", "points": [[0, 0, 0], [1, 0, 0]], "label": "by the viewer"}
        assert _status(vic, "POST", f"/api/projects/{pub}/measurements", line)[0] == 200  # a viewer measures
        status, detail = _status(vic, "DELETE", f"/api/projects/{pub}")
        assert status == 403 and "viewer" in detail
        vic.close()
        bob = _login(browser, base, "bob")
        own = _client(base, tokens["bob"]).post("/api/projects", json={"title": "Bob's"}).json()["id"]
        assert _status(bob, "PUT", f"/api/projects/{own}", {"title": "Bob's bell"})[0] == 200
        assert _status(bob, "PUT", f"/api/projects/{pub}", {"title": "mine"})[0] == 404
        assert _status(bob, "DELETE", f"/api/projects/{pub}")[0] == 404

        # the owner gives bob the editor role in the app: he edits, and still cannot delete
        owner = _login(browser, base, "alice")
        owner.goto(f"{base}/#/projects/{pub}")
        owner.fill(".member-new", "bob")
        owner.select_option(".member-role-new", "editor")
        owner.click("text=Give the role")
        expect(owner.locator(".members")).to_contain_text("bob: editor")
        assert _status(bob, "PUT", f"/api/projects/{pub}", {"title": "Bell"})[0] == 200
        status, detail = _status(bob, "DELETE", f"/api/projects/{pub}")
        assert status == 403 and "only the owner" in detail
        bob.close()

        # unpublish in the app: the next request of every public URL is a 404
        owner.click("button.unpublish")
        expect(owner.locator("button.unpublish")).to_have_count(0)
        for url in (f"/p/{pub}", f"/embed/{pub}/", f"/embed/{pub}/asset/manifest.json",
                    f"/api/projects/{pub}/model.glb", f"/api/projects/{pub}/iiif/manifest.json"):
            assert anon.get(url).status_code == 404, url
        assert anon.get("/oembed", params={"url": f"{base}/p/{pub}"}).status_code == 404
        assert owner.errors == [], owner.errors
        owner.close()

        # the upload rate limit counts each client behind the proxy, not the proxy
        def upload(client):
            return client.post(f"/api/projects/{own}/uploads", files=[("files", ("a.txt", b"x", "text/plain"))])

        first = _client(base, tokens["bob"], source="127.0.0.2")
        codes = [upload(first).status_code for _ in range(4)]
        assert codes[:3] != [429] * 3 and codes[3] == 429, codes
        spoof = {"X-Forwarded-For": "10.9.9.9"}  # a client naming another address is not believed
        assert first.post(f"/api/projects/{own}/uploads", headers=spoof,
                          files=[("files", ("a.txt", b"x", "text/plain"))]).status_code == 429
        direct = _client(f"http://127.0.0.1:{srv.port}", tokens["bob"], source="127.0.0.2")
        assert direct.post(f"/api/projects/{own}/uploads", headers=spoof,
                           files=[("files", ("a.txt", b"x", "text/plain"))]).status_code == 429
        assert upload(_client(base, tokens["bob"], source="127.0.0.3")).status_code != 429
    finally:
        if proxy is not None:
            proxy.terminate()
            proxy.wait(10)
        srv.stop()
