"""The platform server: projects, uploads and a persistent job queue (see docs/server.md).

Layers: ``app`` + ``routes_*`` (thin FastAPI routes) -> ``storage`` (the SQLite database, all
queries), ``uploads`` (checking and keeping files), ``queue`` (huey), ``channel`` (live events and
preview requests), ``jobs`` + ``stages`` (what a worker runs, through the library's public API:
capture, training, bake, render), ``worker`` (worker processes), ``auth`` (token guard).
Nothing else in heritage_nerf imports this package.
"""

from heritage_nerf.server.config import Limits, ServerConfig

__all__ = ["Limits", "ServerConfig", "create_app"]


def create_app(cfg: ServerConfig):
    """The FastAPI app (see :func:`heritage_nerf.server.app.create_app`)."""
    from heritage_nerf.server.app import create_app as _create

    return _create(cfg)
