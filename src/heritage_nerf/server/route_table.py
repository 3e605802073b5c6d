"""The table of routes x roles in docs/server.md, made from the app's routes and server/access.py's
POLICY (a test checks that the doc's table is this one, and that every route has a level).

``python -m heritage_nerf.server.route_table docs/server.md`` rewrites the table in place between
its two marker comments.
"""

from __future__ import annotations

import sys
from pathlib import Path

from heritage_nerf.server.access import POLICY

START, END = "<!-- routes-table: start -->", "<!-- routes-table: end -->"
COLUMNS = ("anonymous", "viewer", "editor", "owner", "admin")
ALLOWED = {  # level -> the columns it lets through (anonymous: only while the project is published)
    "anyone": COLUMNS, "public": COLUMNS, "photos": COLUMNS, "signed": COLUMNS[1:],
    "create": ("editor", "owner", "admin"),
    "admin": ("admin",), "read": COLUMNS[1:], "measure": COLUMNS[1:], "edit": ("editor", "owner", "admin"),
    "own": ("owner", "admin"),
}


def app_routes(app) -> list[tuple[str, str]]:
    """``(method, path)`` of every route of ``app`` that runs the access check (``WS`` for a
    WebSocket), sorted; HEAD is left out (it is GET's)."""
    from fastapi.routing import APIRoute, APIWebSocketRoute

    out = set()

    def walk(routes):
        for r in routes:
            if hasattr(r, "original_router"):  # an included router (FastAPI >= 0.16x keeps them nested)
                walk(r.original_router.routes)
            elif isinstance(r, APIRoute):
                out.update((m, r.path) for m in r.methods if m != "HEAD")
            elif isinstance(r, APIWebSocketRoute):
                out.add(("WS", r.path))

    walk(app.routes)
    return sorted(out, key=lambda mp: (mp[1], mp[0]))


def table(app) -> str:
    """The markdown table: one row per route, its level and ✓ for each role it admits."""
    rows = ["| method | path | level | " + " | ".join(COLUMNS) + " |",
            "|---|---|---|" + "---|" * len(COLUMNS)]
    for method, path in app_routes(app):
        level = POLICY.get((method, path), "admin")
        marks = ["✓" if c in ALLOWED[level] else "·" for c in COLUMNS]
        if level in ("public", "photos"):
            marks[0] = "✓ if published" + (" with its photos" if level == "photos" else "")
        rows.append(f"| {method} | `{path}` | {level} | " + " | ".join(marks) + " |")
    return "\n".join(rows)


def rewrite(doc: Path, app) -> bool:
    """Put the table of ``app`` into ``doc`` between the markers; returns whether it changed."""
    text = doc.read_text()
    if START not in text or END not in text:
        raise SystemExit(f"{doc}: add the lines {START} and {END} where the table goes")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    new = f"{head}{START}\n{table(app)}\n{END}{tail}"
    doc.write_text(new)
    return new != text


def documented_table(doc: Path) -> str:
    """The table now in ``doc`` (between the markers)."""
    return doc.read_text().split(START, 1)[1].split(END, 1)[0].strip()


if __name__ == "__main__":
    import tempfile

    from heritage_nerf.server.app import create_app
    from heritage_nerf.server.config import ServerConfig

    target = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/server.md")
    with tempfile.TemporaryDirectory() as d:
        print(f"{target}: {'rewritten' if rewrite(target, create_app(ServerConfig(data_dir=d))) else 'unchanged'}")
