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


class Guard:
    """ASGI middleware: token check, then ``Content-Length`` against the request limit."""

    def __init__(self, app, token: str | None, max_request_bytes: int):
        self.app, self.token, self.max_request = app, token, max_request_bytes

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
            for k, v in scope.get("headers", []):
                if k.lower() == b"content-length" and v.isdigit() and int(v) > self.max_request:
                    return await _reply(send, 413, f"the request is larger than the limit of {self.max_request} "
                                                   "bytes: upload fewer or smaller files per request")
        return await self.app(scope, receive, send)


async def _reply(send, status: int, detail: str) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
    await send({"type": "http.response.body", "body": body})


async def _redirect(send, location: str) -> None:
    await send({"type": "http.response.start", "status": 303,
                "headers": [(b"location", location.encode()), (b"content-length", b"0")]})
    await send({"type": "http.response.body", "body": b""})
