"""Access token and request-size guard, as one ASGI middleware in front of every route.

With a token set (always, when bound beyond loopback) every HTTP request and WebSocket needs it:
``Authorization: Bearer TOKEN``, the ``hnerf_token`` cookie the login page sets, or -- WebSockets
only, since browsers cannot set their headers -- ``?token=``. The login page itself is open.
"""

from __future__ import annotations

import hmac
import json
from http.cookies import SimpleCookie
from urllib.parse import parse_qs

from starlette.exceptions import HTTPException

COOKIE = "hnerf_token"
OPEN_PATHS = {"/login", "/api/login"}
NEED_TOKEN = ("this server needs its access token: send the header 'Authorization: Bearer TOKEN' "
              "(the token hnerf serve printed, or --token) or log in at /login")

LOGIN_PAGE = """<!doctype html><meta charset="utf-8"><title>heritage-nerf: log in</title>
<body style="font-family:sans-serif;max-width:30em;margin:4em auto">
<h1>heritage-nerf</h1><p>Enter the access token that <code>hnerf serve</code> printed.</p>
<form method="post" action="/api/login"><input name="token" type="password" size="40" autofocus>
<button>Log in</button></form></body>"""


def _token_of(scope) -> str | None:
    headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
    auth = headers.get("authorization", "")
    if auth.lower().startswith("bearer "):
        return auth[7:].strip()
    if "cookie" in headers:
        c = SimpleCookie()
        try:
            c.load(headers["cookie"])
        except Exception:  # noqa: BLE001  (a malformed cookie header is no token)
            c = {}
        if COOKIE in c:
            return c[COOKIE].value
    if scope["type"] == "websocket":
        q = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        if q.get("token"):
            return q["token"][0]
    return None


UPLOAD_SUFFIX = "/uploads"
"""Only uploads (``POST /api/projects/{id}/uploads``) may send more than ``max_json_bytes``."""


class Guard:
    """ASGI middleware: token check, then the body's size: ``Content-Length`` against the request
    limit, and any body but an upload's (JSON, forms) held to ``max_json_bytes`` as it is read,
    so that a large or endless (chunked) JSON body is refused before it fills the memory."""

    def __init__(self, app, token: str | None, max_request_bytes: int, max_json_bytes: int = 1 << 20):
        self.app, self.token, self.max_request, self.max_json = app, token, max_request_bytes, max_json_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        if self.token and scope["path"] not in OPEN_PATHS:
            given = _token_of(scope)
            if not given or not hmac.compare_digest(given.encode(), self.token.encode()):
                if scope["type"] == "websocket":  # closing before accepting: the handshake gets 403
                    await receive()  # the connect message
                    await send({"type": "websocket.close", "code": 4401, "reason": "access token needed"})
                    return
                if scope["path"] == "/" and scope.get("method") in ("GET", "HEAD"):  # a browser opening the app
                    return await _redirect(send, "/login")
                return await _reply(send, 401, NEED_TOKEN)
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
