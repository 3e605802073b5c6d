"""The guard in front of every route (one ASGI middleware): who is asking, same-origin writes, body size.

Who is asking (a :class:`~heritage_nerf.server.access.Principal`, kept in the request's scope for
server/access.py): ``Authorization: Bearer`` with the server's ``--token`` or an account's API
token; the ``hnerf_session`` cookie of a login; the ``hnerf_token`` cookie of a token login; and --
WebSockets only, since browsers cannot set their headers -- ``?token=``. A server with neither a
token nor an account is ``open`` (the loopback single user). Otherwise a request with none of these
is anonymous and reaches only :data:`ANONYMOUS_PATHS` (the published documents, the login); a
wrong Bearer token is a 401 on any path.

Cookies are sent by the browser on its own, so a write (any method but GET / HEAD / OPTIONS) that
carries one must come from this origin: its ``Origin`` (or, lacking that, ``Referer``) must be the
server's own (``Host``, or ``--public-url``). A write with a foreign ``Origin`` is refused whatever
it carries, so that another site cannot drive a loopback ``open`` server either.

An ``open`` server also answers only to its own names (:func:`host_allowed`: an IP address,
``localhost``, its ``--host``, its ``--public-url``): a page of another site that points its own
name at 127.0.0.1 (DNS rebinding) is same-origin with itself, so its Origin check passes, but its
``Host`` is its own name, and it is refused.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import re
from http.cookies import SimpleCookie
from urllib.parse import parse_qs, urlsplit

from starlette.exceptions import HTTPException

from heritage_nerf.server.access import SCOPE_KEY, Principal

COOKIE = "hnerf_token"
SESSION_COOKIE = "hnerf_session"
SAFE_METHODS = {"GET", "HEAD", "OPTIONS"}
ANONYMOUS_PATHS = re.compile(
    r"/login|/api/(?:login|logout|setup)|/oembed|/p/[^/]+/?|/embed/[^/]+/.*"
    r"|/api/projects/[^/]+/(?:model\.glb|paradata\.json|metadata\.jsonld|iiif/manifest\.json"
    r"|views(?:/[^/]+/photo)?)")
"""What an anonymous request may reach at all (access.py then checks that the project is published)."""
NEED_TOKEN = ("this server needs you to log in: open /login, or send the header 'Authorization: Bearer TOKEN' "
              "(your account's API token, or the token hnerf serve printed / --token)")
WRONG_TOKEN = ("the Bearer token is not this server's --token nor an account's API token: check it (an account "
               "makes a new one in the app, or with POST /api/me/token)")
WRONG_HOST = ("this server has no access token and answers only as 127.0.0.1, localhost or the name it was "
              "started with (--host / --public-url); the request named another host, as a page of another site "
              "that points its name at this machine would: open the app at http://127.0.0.1:PORT, or start "
              "hnerf serve with --token or accounts")
CROSS_SITE = ("a change sent from another site (its Origin is not this server's) is refused: make it from "
              "this server's own pages, or from a script with 'Authorization: Bearer TOKEN'")


def _headers(scope) -> dict[str, str]:
    return {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}


def cookies_of(headers: dict[str, str]) -> dict[str, str]:
    """The cookies of a request's headers (``{}`` when the header is malformed)."""
    c = SimpleCookie()
    try:
        c.load(headers.get("cookie", ""))
    except Exception:  # noqa: BLE001  (a malformed cookie header carries no credential)
        return {}
    return {k: m.value for k, m in c.items()}


def find_principal(scope, token: str | None, accounts) -> Principal | None:
    """The principal of a request (None: it sent a Bearer token that is nobody's: a 401)."""
    headers = _headers(scope)
    auth = headers.get("authorization", "")
    bearer = auth[7:].strip() if auth.lower().startswith("bearer ") else None
    if bearer is None and scope["type"] == "websocket":
        bearer = (parse_qs(scope.get("query_string", b"").decode("latin-1")).get("token") or [None])[0]
    if bearer is not None:
        if token and hmac.compare_digest(bearer.encode(), token.encode()):
            return Principal("token", via="bearer")
        user = accounts.api_user(bearer)
        return Principal("account", user, via="bearer") if user else None
    cookies = cookies_of(headers)
    if token and COOKIE in cookies and hmac.compare_digest(cookies[COOKIE].encode(), token.encode()):
        return Principal("token", via="cookie")
    if SESSION_COOKIE in cookies:
        user = accounts.session_user(cookies[SESSION_COOKIE])
        if user:
            return Principal("account", user, via="cookie")
    if not token and not accounts.any():
        return Principal("open")
    return Principal("anonymous")


def own_origins(scope, public_url: str = "") -> set[str]:
    """The origins this request's server answers as: its ``Host`` on its scheme, and ``public_url``'s."""
    out = set()
    host = _headers(scope).get("host")
    if host:
        scheme = scope.get("scheme", "http")
        scheme = {"ws": "http", "wss": "https"}.get(scheme, scheme)  # a WebSocket's page is http(s)
        out.add(f"{scheme}://{host}".lower())
    if public_url:
        u = urlsplit(public_url)
        out.add(f"{u.scheme}://{u.netloc}".lower())
    return out


def host_allowed(scope, bind_host: str = "", public_url: str = "") -> bool:
    """Whether the ``Host`` of a request names this server: an IP address (a name nobody can point
    elsewhere), ``localhost`` or a ``*.localhost`` name, ``bind_host`` or ``public_url``'s host.
    A request without a ``Host`` (HTTP/1.0, no browser sends one) is allowed."""
    host = _headers(scope).get("host")
    if not host:
        return True
    name = urlsplit(f"//{host}").hostname or ""
    try:
        ipaddress.ip_address(name)
        return True
    except ValueError:
        pass
    names = {"localhost", (bind_host or "").lower()}
    if public_url:
        names.add((urlsplit(public_url).hostname or "").lower())
    return name in names or name.endswith(".localhost")


def cross_site(scope, principal: Principal, public_url: str = "") -> bool:
    """Whether a write must be refused as cross-site: a foreign ``Origin``, or a cookie-carried
    credential without an ``Origin`` / ``Referer`` of this server. A WebSocket (which browsers
    open with cookies and an ``Origin`` from any page) is refused for a foreign ``Origin``."""
    headers = _headers(scope)
    if scope["type"] == "websocket":
        origin = headers.get("origin")
        return origin is not None and origin.lower() not in own_origins(scope, public_url)
    if scope.get("method") in SAFE_METHODS:
        return False
    origin = headers.get("origin")
    if origin is None and headers.get("referer"):
        u = urlsplit(headers["referer"])
        origin = f"{u.scheme}://{u.netloc}"
    if origin is None:
        return principal.via == "cookie"
    return origin.lower() not in own_origins(scope, public_url)


UPLOAD_SUFFIX = "/uploads"
"""Only uploads (``POST /api/projects/{id}/uploads``) may send more than ``max_json_bytes``."""


class Guard:
    """ASGI middleware: the principal (refusing a wrong token, and anonymous requests beyond
    :data:`ANONYMOUS_PATHS`), the same-origin check of writes, then the body's size:
    ``Content-Length`` against the request limit, and any body but an upload's (JSON, forms) held
    to ``max_json_bytes`` as it is read, so that a large or endless (chunked) JSON body is refused
    before it fills the memory.

    Args:
        platform: the :class:`~heritage_nerf.server.deps.Platform` (its ``cfg.token``, ``accounts``).
    """

    def __init__(self, app, platform, max_request_bytes: int, max_json_bytes: int = 1 << 20):
        self.app, self.platform, self.max_request, self.max_json = app, platform, max_request_bytes, max_json_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        cfg = self.platform.cfg
        principal = find_principal(scope, cfg.token, self.platform.accounts)
        if principal is None or (principal.anonymous and not ANONYMOUS_PATHS.fullmatch(scope["path"])):
            if scope["type"] == "websocket":  # closing before accepting: the handshake gets 403
                await receive()  # the connect message
                await send({"type": "websocket.close", "code": 4401, "reason": "access token needed"})
                return
            if principal is not None and scope["path"] == "/" and scope.get("method") in ("GET", "HEAD"):
                return await _redirect(send, "/login")  # a browser opening the app
            return await _reply(send, 401, WRONG_TOKEN if principal is None else NEED_TOKEN)
        if principal.kind == "open" and not host_allowed(scope, cfg.host, cfg.public_url):
            if scope["type"] == "websocket":
                await receive()
                await send({"type": "websocket.close", "code": 4403, "reason": "another host's name"})
                return
            return await _reply(send, 403, WRONG_HOST)
        if cross_site(scope, principal, cfg.public_url):
            if scope["type"] == "websocket":
                await receive()
                await send({"type": "websocket.close", "code": 4403, "reason": "another site's page"})
                return
            return await _reply(send, 403, CROSS_SITE)
        scope[SCOPE_KEY] = principal
        if scope["type"] == "http":
            upload = scope["path"].rstrip("/").endswith(UPLOAD_SUFFIX)
            limit = self.max_request if upload else self.max_json
            for k, v in scope.get("headers", []):
                if k.lower() == b"content-length" and v.isdigit() and int(v) > limit:
                    return await _reply(send, 413, _too_large(limit, upload))
            if not upload:
                return await self._capped_call(scope, receive, send, limit)
        return await self.app(scope, receive, send)

    async def _capped_call(self, scope, receive, send, limit: int):
        started = False

        async def tracking_send(message):
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            return await self.app(scope, _capped(receive, limit), tracking_send)
        except BodyTooLarge as e:
            if not started:  # the usual case: a route reads its whole body before it answers
                await _reply(send, 413, e.detail)


def _too_large(limit: int, upload: bool) -> str:
    if upload:
        return f"the request is larger than the limit of {limit} bytes: upload fewer or smaller files per request"
    return f"the request body is larger than the limit of {limit} bytes for settings and metadata: send less"


class BodyTooLarge(HTTPException):
    """A non-upload body went past its limit while being read: a 413 (an ``HTTPException``, so
    that FastAPI's body parsing passes it on instead of calling it a parse error)."""

    def __init__(self, detail: str):
        super().__init__(413, detail)


def _capped(receive, limit: int):
    """``receive`` that raises :class:`BodyTooLarge` once the body passes ``limit`` bytes."""
    seen = 0

    async def wrapped():
        nonlocal seen
        message = await receive()
        if message["type"] == "http.request":
            seen += len(message.get("body", b""))
            if seen > limit:
                raise BodyTooLarge(_too_large(limit, False))
        return message

    return wrapped


async def _reply(send, status: int, detail: str) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
    await send({"type": "http.response.body", "body": body})


async def _redirect(send, location: str) -> None:
    await send({"type": "http.response.start", "status": 303,
                "headers": [(b"location", location.encode()), (b"content-length", b"0")]})
    await send({"type": "http.response.body", "body": b""})
