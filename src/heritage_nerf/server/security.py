"""Response headers every page and answer carries, and the page policy (CSP) the app passes.

One ASGI middleware, outermost, so that refusals of the token / size guard carry them too:

- every response: ``X-Content-Type-Options: nosniff``, ``Referrer-Policy: no-referrer`` and
  ``Cross-Origin-Resource-Policy: same-origin`` (no other site may embed an answer as a resource);
- HTML pages: a Content-Security-Policy that allows only this origin's scripts (no inline script,
  no ``eval``), its images / blobs (the viewer's textures), WebSockets back to it, and framing by
  ``frame_ancestors`` -- ``'self'`` for the app (``/``) and the login page, which act on the
  user's behalf; every other page (a published viewer page), and ``/`` asked for with ``embed=1``
  in its query string (``/?embed=1#/...``: the hash never reaches the server), takes
  ``embed_ancestors`` (default ``*``: the viewer is made to be embedded in other sites' iframes).

There is no CORS middleware on purpose: a page of another origin can send simple requests but never
read an answer (no ``Access-Control-Allow-Origin``), and a preflighted request (JSON, a token
header) is refused by the browser before it is sent.
"""

from __future__ import annotations

from urllib.parse import parse_qs

APP_PAGES = {"/", "/login", "/index.html"}
"""The pages that act on the user's behalf: framed only by this origin."""
COMMON = [(b"x-content-type-options", b"nosniff"), (b"referrer-policy", b"no-referrer"),
          (b"cross-origin-resource-policy", b"same-origin")]


def page_policy(frame_ancestors: str) -> str:
    """The CSP of the app and viewer pages, framed by ``frame_ancestors`` (a CSP source list)."""
    return ("default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
            "img-src 'self' data: blob:; media-src 'self' blob:; connect-src 'self' ws: wss:; "
            "worker-src 'self' blob:; font-src 'self' data:; object-src 'none'; base-uri 'self'; "
            f"form-action 'self'; frame-ancestors {frame_ancestors}")


class SecurityHeaders:
    """ASGI middleware adding :data:`COMMON` to every HTTP response and the CSP to HTML ones."""

    def __init__(self, app, frame_ancestors: str = "'self'", embed_ancestors: str = "*"):
        self.app = app
        self.page = page_policy(frame_ancestors).encode()
        self.embed = page_policy(embed_ancestors).encode()

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        own = scope["path"] in APP_PAGES and query.get("embed") != ["1"]
        policy = self.page if own else self.embed

        async def send_with_headers(message):
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                have = {k.lower() for k, _ in headers}
                headers += [(k, v) for k, v in COMMON if k not in have]
                ctype = next((v for k, v in headers if k.lower() == b"content-type"), b"")
                if ctype.startswith(b"text/html") and b"content-security-policy" not in have:
                    headers.append((b"content-security-policy", policy))
                message = {**message, "headers": headers}
            await send(message)

        return await self.app(scope, receive, send_with_headers)
