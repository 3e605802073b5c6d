"""What the routes share: the platform's objects and the lookups every route starts with.

The routes import from here, never from ``app.py`` (which imports the routes) or from each other,
so the server's layers go one way: app -> routes_* -> deps -> storage / queue / config.
"""

from __future__ import annotations

from dataclasses import dataclass

from fastapi import HTTPException, Request

from heritage_nerf.server.accounts import Accounts
from heritage_nerf.server.config import ServerConfig
from heritage_nerf.server.queue import JobQueue
from heritage_nerf.server.quotas import Guards
from heritage_nerf.server.storage import Store


@dataclass
class Platform:
    """What every route needs (``request.app.state.platform``)."""

    cfg: ServerConfig
    store: Store
    queue: JobQueue
    channel: object
    guards: Guards | None = None
    """Quotas, queue length and upload rate (made from ``cfg`` when not given)."""
    accounts: Accounts | None = None
    """Accounts, sessions and project roles (made on ``store`` when not given)."""

    def __post_init__(self):
        if self.guards is None:
            self.guards = Guards(self.cfg.quotas, self.cfg.data_dir)
        if self.accounts is None:
            self.accounts = Accounts(self.store)


def platform_of(request) -> Platform:
    """The platform of the app that received ``request`` (an HTTP request or a WebSocket)."""
    return request.app.state.platform


def project_or_404(request: Request, pid: str) -> dict:
    """The project ``pid`` (a 404 saying how to find one when there is none). Whether the caller
    may see it was decided before the route ran (server/access.py)."""
    p = platform_of(request).store.project(pid)
    if p is None:
        raise HTTPException(404, f"no project {pid!r}: create one with POST /api/projects (list them with "
                                 "GET /api/projects)")
    return p


def base_url(request: Request) -> str:
    """This server's root URL as the public reaches it: ``--public-url`` when set (behind a proxy
    the request's own host is the proxy's view), else the request's; ends with ``/``."""
    public = platform_of(request).cfg.public_url
    return public.rstrip("/") + "/" if public else str(request.base_url)


def client_of(request) -> str:
    """The client's address (the upload and login rate limits count per address). Behind a
    ``--trusted-proxy``, uvicorn has already put the address from ``X-Forwarded-For`` here."""
    return request.client.host if request.client else "unknown"


def job_or_404(request: Request, jid: str) -> dict:
    """The job ``jid`` (a 404 saying how to list them when there is none)."""
    job = platform_of(request).store.job(jid)
    if job is None:
        raise HTTPException(404, f"no job {jid!r}: list a project's jobs with GET /api/projects/{{id}}/jobs")
    return job


def asset_dir(request: Request, pid: str):
    """The directory of project ``pid``'s latest baked asset (a 404 saying how to make one)."""
    project_or_404(request, pid)
    pf = platform_of(request)
    art = pf.store.latest_artifact(pid, "asset")
    if art is None:
        raise HTTPException(404, "this project has no baked asset yet: run a pipeline (or bake) job and wait "
                                 "for it to finish")
    return pf.cfg.data_dir / art["path"]


def public_annotation(a: dict) -> dict:
    """An annotation as clients see it."""
    return {"id": a["id"], **a["body"], "created": a["created"], "updated": a["updated"]}
