"""A small HTTP server for the web viewer and one baked asset (``hnerf view``).

Routes: ``/`` and ``/app/...`` are the built viewer (``viewer/static``, made by ``npm run build`` in
``web/``); ``/asset/NAME`` are the regular files directly inside the asset directory. No
directory listings; names with a path separator, ``..`` or a leading dot are refused, and
symbolic links that leave the directory are not followed. Standard library only (and the
project's own measuring maths).

The one thing it writes is the asset's ``measurements.json`` (viewer/saved.py): ``GET
/api/measurements`` lists them, ``POST`` saves one, ``DELETE /api/measurements/ID`` removes one,
so a user without the platform keeps what they measured. ``writable=False`` (``hnerf view
--read-only``) refuses the writes; so does any request from another origin.
"""

from __future__ import annotations

import errno
import json
import os
import sys
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

from heritage_nerf.viewer import saved

STATIC = Path(__file__).with_name("static")

MIME = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".json": "application/json",
    ".png": "image/png",
    ".obj": "text/plain; charset=utf-8",
    ".bin": "application/octet-stream",
    ".svg": "image/svg+xml",
    ".ico": "image/x-icon",
    ".txt": "text/plain; charset=utf-8",
    ".mp4": "video/mp4",
    ".webm": "video/webm",
}


PAGE_POLICY = ("default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
               "img-src 'self' data: blob:; media-src 'self' blob:; connect-src 'self'; worker-src 'self' blob:; "
               "object-src 'none'; base-uri 'self'; form-action 'none'; frame-ancestors *")
"""The viewer page's CSP: only its own scripts and files; any site may frame it (it is made to be
embedded); the platform's pages have their own (server/security.py)."""


class ViewerError(Exception):
    """The viewer cannot be served (bad asset directory, busy port, viewer not built)."""


def check_asset_dir(asset_dir) -> dict:
    """The parsed manifest of ``asset_dir`` after the cheap checks the viewer relies on
    (manifest format and version, every page file present); :class:`ViewerError` otherwise."""
    from heritage_nerf.bake.manifest import AssetError, page_file_names, read_manifest

    root = Path(asset_dir)
    if not root.is_dir():
        raise ViewerError(f"{root} is not a directory (give the directory written by hnerf bake)")
    try:
        man = read_manifest(root)
    except AssetError as e:
        raise ViewerError(str(e)) from None
    names = [man["mlp"].get("file", "mlp.json") if isinstance(man["mlp"], dict) else "mlp.json"]
    names += [n for p in man["pages"] for n in page_file_names(p)]
    for name in names:
        if not _plain_name(name) or not (root / name).is_file():
            raise ViewerError(f"{root}: {name} is missing (the manifest lists it)")
    return man


def _plain_name(name: str) -> bool:
    return bool(name) and "/" not in name and "\\" not in name and not name.startswith(".") and "\0" not in name


class _Handler(BaseHTTPRequestHandler):
    server_version = "hnerf-view"
    protocol_version = "HTTP/1.1"

    def do_GET(self) -> None:  # noqa: N802 (http.server's naming)
        self._serve(body=True)

    def do_HEAD(self) -> None:  # noqa: N802
        self._serve(body=False)

    def _resolve(self, url_path: str) -> Path | None:
        path = unquote(urlsplit(url_path).path)
        srv: ViewerServer = self.server.owner  # type: ignore[attr-defined]
        if path in ("/", "/index.html"):
            return srv.static / "index.html"
        if path.startswith("/asset/"):
            return _inside(srv.asset_dir, path[len("/asset/"):])
        if path.startswith("/app/"):
            return _inside(srv.static / "app", path[len("/app/"):])
        if path in ("/build-info.json",):
            return _inside(srv.static, path[1:])
        return None

    def _serve(self, body: bool) -> None:
        if body and urlsplit(self.path).path == saved.ROUTE:
            self._measurements("GET")
            return
        f = self._resolve(self.path)
        if f is None:
            self._error(HTTPStatus.NOT_FOUND, "not found")
            return
        try:
            data = f.read_bytes()
        except OSError:
            self._error(HTTPStatus.NOT_FOUND, "not found")
            return
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", MIME.get(f.suffix.lower(), "application/octet-stream"))
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-cache")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        if f.suffix.lower() == ".html":
            self.send_header("Content-Security-Policy", PAGE_POLICY)
        self.end_headers()
        if body:
            self.wfile.write(data)

    def _error(self, status: HTTPStatus, text: str) -> None:
        data = f"{int(status)} {text}\n".encode()
        self.send_response(status)
        self.send_header("Content-Type", "text/plain; charset=utf-8")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(data)

    def _json(self, status: HTTPStatus, obj) -> None:
        data = (json.dumps(obj) + "\n").encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        self.wfile.write(data)

    def _measurements(self, method: str) -> None:
        """``/api/measurements[/ID]``: list, save, delete (viewer/saved.py does the work)."""
        srv: ViewerServer = self.server.owner  # type: ignore[attr-defined]
        path = urlsplit(self.path).path
        mid = path[len(saved.ROUTE) + 1:] if path.startswith(saved.ROUTE + "/") else None
        try:
            if method == "GET" and mid is None:
                self._json(HTTPStatus.OK, saved.listing(srv.asset_dir, srv.writable))
                return
            if method not in ("POST", "DELETE") or (method == "POST") != (mid is None):
                raise saved.Refused(HTTPStatus.METHOD_NOT_ALLOWED, f"{method} {path}: use GET or POST "
                                    f"{saved.ROUTE}, or DELETE {saved.ROUTE}/ID")
            saved.check_write(srv.writable, self.headers)
            if method == "POST":
                self._json(HTTPStatus.CREATED, saved.add(srv.asset_dir, self._body()))
            else:
                saved.delete(srv.asset_dir, mid)
                self._json(HTTPStatus.OK, {"deleted": mid})
        except saved.Refused as e:
            self._json(e.status, {"detail": str(e)})

    def _body(self):
        ctype = self.headers.get("Content-Type", "").split(";")[0].strip().lower()
        if ctype != "application/json":
            raise saved.Refused(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, "send the measurement as application/json")
        try:
            n = int(self.headers.get("Content-Length", "0"))
        except ValueError:
            n = -1
        if not 0 < n <= saved.MAX_BODY:
            raise saved.Refused(HTTPStatus.BAD_REQUEST, f"a measurement is a JSON body of 1 to {saved.MAX_BODY} bytes")
        try:
            return json.loads(self.rfile.read(n))
        except (ValueError, UnicodeDecodeError):
            raise saved.Refused(HTTPStatus.BAD_REQUEST, "the body is not valid JSON") from None

    def do_POST(self) -> None:  # noqa: N802
        if urlsplit(self.path).path.startswith(saved.ROUTE):
            self._measurements("POST")
            return
        self._error(HTTPStatus.METHOD_NOT_ALLOWED, "this server only saves measurements (POST /api/measurements)")

    def do_DELETE(self) -> None:  # noqa: N802
        if urlsplit(self.path).path.startswith(saved.ROUTE + "/"):
            self._measurements("DELETE")
            return
        self._error(HTTPStatus.METHOD_NOT_ALLOWED, "this server only deletes measurements")

    do_PUT = do_PATCH = do_POST  # noqa: N815

    def log_message(self, format, *args) -> None:  # noqa: A002
        if self.server.owner.verbose:  # type: ignore[attr-defined]
            sys.stderr.write(f"{self.address_string()} {format % args}\n")


def _inside(root: Path, name: str) -> Path | None:
    """``root/name`` when ``name`` is one plain file name of a regular file inside ``root``."""
    if not _plain_name(name):
        return None
    p = root / name
    try:
        real, base = p.resolve(strict=True), root.resolve(strict=True)
    except OSError:
        return None
    if real.parent != base or not real.is_file():
        return None
    return real


class ViewerServer:
    """The viewer and one asset over HTTP.

    ``start()`` serves from a background thread (tests); ``serve_forever()`` blocks (the CLI);
    ``shutdown()`` stops either. Also a context manager (starts and shuts down).
    """

    def __init__(self, asset_dir, host: str = "127.0.0.1", port: int = 8000, *, check: bool = True,
                 verbose: bool = False, static: Path = STATIC, writable: bool = True):
        self.asset_dir = Path(asset_dir).resolve()
        self.writable = writable  # measurements.json may be written (hnerf view --read-only: not)
        self.static = Path(static)
        self.verbose = verbose
        if not (self.static / "index.html").is_file():
            raise ViewerError(f"the web viewer is not built ({self.static}/index.html is missing): "
                              "run 'npm ci && npm run build' in web/")
        if check:
            check_asset_dir(self.asset_dir)
        try:
            self.httpd = ThreadingHTTPServer((host, port), _Handler)
        except OSError as e:
            if e.errno in (errno.EADDRINUSE, errno.EACCES):
                raise ViewerError(f"cannot listen on {host}:{port}: {os.strerror(e.errno)} "
                                  "(choose another --port)") from None
            raise ViewerError(f"cannot listen on {host}:{port}: {e}") from None
        self.httpd.daemon_threads = True
        self.httpd.owner = self  # type: ignore[attr-defined]
        self._thread: threading.Thread | None = None

    @property
    def host(self) -> str:
        return self.httpd.server_address[0]

    @property
    def port(self) -> int:
        return self.httpd.server_address[1]

    @property
    def url(self) -> str:
        host = self.host
        if ":" in host:
            host = f"[{host}]"
        return f"http://{host}:{self.port}/"

    def start(self) -> "ViewerServer":
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="hnerf-view", daemon=True)
        self._thread.start()
        return self

    def serve_forever(self) -> None:
        self.httpd.serve_forever()

    def shutdown(self) -> None:
        if self._thread is not None:
            self.httpd.shutdown()
            self._thread.join()
            self._thread = None
        self.httpd.server_close()

    def __enter__(self) -> "ViewerServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.shutdown()


def serve(asset_dir, host: str = "127.0.0.1", port: int = 8000, **kwargs) -> ViewerServer:
    """A :class:`ViewerServer` for ``asset_dir`` listening on ``host:port`` (``port=0``: any free
    port), not yet serving: call ``.start()`` (background thread) or ``.serve_forever()``."""
    return ViewerServer(asset_dir, host, port, **kwargs)
