"""oEmbed (https://oembed.com/, version 1.0) for a project page: a ``rich`` answer whose ``html``
is an iframe of the embeddable viewer (``embed/{pid}/?ui=0&embed=1``).

A consumer asks ``/oembed?url=PAGE[&maxwidth=W][&maxheight=H][&format=json]``; the URL must be
one of this server's project pages (``/#/projects/{pid}`` or ``.../viewer`` in the web app,
``/embed/{pid}/`` or the public page ``/p/{pid}``), on this host. The spec's answers for what it
cannot serve: 404 for a URL it has no page for, 501 for a format other than JSON.
"""

from __future__ import annotations

import html
import re
from urllib.parse import urlsplit

from heritage_nerf.publish import PublishError

DEFAULT_SIZE = (800, 600)
_PAGE = re.compile(r"/?#?/?(?:projects|embed|p)/(?P<pid>[0-9a-f]{16})(?:/viewer)?/?")


class OEmbedError(PublishError):
    """A request oEmbed answers with ``status`` (404, 501, 400)."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


def project_of_url(url: str, host: str) -> str:
    """The project id a page URL of this server names. ``host`` is this server's ``host[:port]``.

    Raises: :class:`OEmbedError` 404 for another host or a URL that names no project page."""
    if not url:
        raise OEmbedError(400, "url: give the page to embed, e.g. /oembed?url=http://HOST/#/projects/ID/viewer")
    try:
        parts = urlsplit(url)
    except ValueError:  # e.g. "http://[": an unclosed IPv6 host (found by the reliability fuzzer)
        raise OEmbedError(400, f"url {url[:100]!r} is not a valid URL") from None
    if parts.scheme not in ("http", "https") or not parts.netloc:
        raise OEmbedError(404, f"url {url[:100]!r} is not an http(s) URL of this server")
    if parts.netloc.lower() != host.lower():
        raise OEmbedError(404, f"url {url[:100]!r} is on {parts.netloc!r}, not on this server ({host}): "
                               "ask that site's own oEmbed endpoint")
    path = parts.path if parts.path not in ("", "/") else "#" + parts.fragment
    m = _PAGE.fullmatch(path)
    if not m:
        raise OEmbedError(404, f"url {url[:100]!r} is not a project page: use http://{host}/#/projects/ID/viewer")
    return m["pid"]


def _size(v, name: str) -> int | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or v < 16:
        raise OEmbedError(400, f"{name} must be a whole number of pixels, at least 16")
    return v


def oembed_response(meta: dict, *, pid: str, base: str, maxwidth: int | None = None,
                    maxheight: int | None = None, embed_url: str | None = None) -> dict:
    """The oEmbed JSON object (type ``rich``) for project ``pid``: width and height are the default
    800 x 600 scaled down (aspect kept) to fit ``maxwidth`` / ``maxheight``."""
    mw, mh = _size(maxwidth, "maxwidth"), _size(maxheight, "maxheight")
    w, h = DEFAULT_SIZE
    k = min(1.0, (mw or w) / w, (mh or h) / h)
    w, h = max(16, int(w * k)), max(16, int(h * k))
    base = base if base.endswith("/") else base + "/"
    src = embed_url or f"{base}embed/{pid}/?ui=0&embed=1"
    title = str(meta.get("title") or meta.get("object") or "3D model")
    out = {"type": "rich", "version": "1.0", "title": title, "provider_name": "heritage-nerf", "provider_url": base,
           "width": w, "height": h,
           "html": (f'<iframe src="{html.escape(src)}" width="{w}" height="{h}" title="{html.escape(title)}" '
                    'style="border:0" allow="fullscreen" loading="lazy"></iframe>')}
    if isinstance(meta.get("creator"), str) and meta["creator"].strip():
        out["author_name"] = meta["creator"].strip()
    from heritage_nerf.publish.licences import known_licence

    if known_licence(meta.get("licence")):
        out["license_url"] = known_licence(meta.get("licence"))
    return out
