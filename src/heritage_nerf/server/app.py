"""The FastAPI app: settings, shared objects, the lease reaper and health. Routes live in
server/routes_*.py (login and accounts in routes_accounts.py; who may call what is access.py's);
all storage work is in server/storage.py.

The web process never runs a job: it records jobs, enqueues their ids, and re-enqueues jobs whose
worker stopped renewing its lease (at start and every ``cfg.reap_seconds``).
"""

from __future__ import annotations

import logging
import shutil
import threading
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import Depends, FastAPI, Request
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

from heritage_nerf import __version__
from heritage_nerf.server import routes_jobs, routes_projects, routes_results
from heritage_nerf.server.access import authorize
from heritage_nerf.server.auth import Guard
from heritage_nerf.server.channel import make_channel
from heritage_nerf.server.config import ServerConfig
from heritage_nerf.server.deps import Platform, platform_of
from heritage_nerf.server.openapi_links import add_links
from heritage_nerf.server.queue import JobQueue
from heritage_nerf.server.security import SecurityHeaders
from heritage_nerf.server.storage import Store

__all__ = ["Platform", "create_app", "platform_of", "reap"]

log = logging.getLogger("heritage_nerf.server")
STATIC = Path(__file__).parent / "static"
"""The built web app (web/app: cd web/app && npm ci && npm run build)."""


def reap(p: Platform, startup: bool = False) -> list[str]:
    """Re-queue jobs whose lease went stale; at startup, and whenever the queue holds fewer
    messages than there are queued jobs, also re-send every queued job's message (one may have
    been lost with a killed process or a restarted Redis; duplicates are skipped by the claim)."""
    ids = []
    for job in p.store.requeue_stale(p.cfg.lease_seconds):
        log.warning("job %s: its worker stopped renewing the lease; re-queued", job["id"])
        p.queue.enqueue(job)
        ids.append(job["id"])
    queued = [j for j in p.store.jobs(states=("queued",)) if j["id"] not in ids]
    if not startup and queued:
        # fewer messages than queued jobs: the queue lost some (Redis restarted without persistence,
        # say) -- send every queued job's again; the claim skips the duplicates
        pending = p.queue.pending()
        if pending < len(queued):
            log.warning("%d queued jobs but %d queue messages: sending them again", len(queued), pending)
            startup = True
    if startup:
        for job in queued:
            p.queue.enqueue(job)
            ids.append(job["id"])
    return ids


def _reaper(p: Platform, stop: threading.Event) -> None:
    while not stop.wait(p.cfg.reap_seconds):
        try:
            reap(p)
        except Exception:  # noqa: BLE001  (a busy database: the next round retries)
            log.exception("reaper round failed")


def create_app(cfg: ServerConfig) -> FastAPI:
    """The platform's HTTP app for ``cfg`` (creates the data dir and database if needed)."""
    cfg.check()
    store = Store(cfg.data_dir, wal=cfg.queue_kind != "redis")
    queue = JobQueue(cfg)
    queue.check()
    platform = Platform(cfg, store, queue, make_channel(cfg))

    @asynccontextmanager
    async def lifespan(app):
        for d in (cfg.data_dir / "projects").glob("*/uploads/.staging-*"):  # uploads cut off by a crash
            shutil.rmtree(d, ignore_errors=True)
        stop = threading.Event()
        reap(platform, startup=True)
        t = threading.Thread(target=_reaper, args=(platform, stop), daemon=True, name="hnerf-reaper")
        t.start()
        yield
        stop.set()
        t.join(timeout=5)

    # every route first asks server/access.py whether this principal may call it
    app = FastAPI(title="heritage-nerf platform", version=__version__, lifespan=lifespan,
                  dependencies=[Depends(authorize)],
                  description="Projects, uploads and jobs (capture -> training -> bake -> video) of heritage-nerf.")
    app.state.platform = platform
    app.include_router(routes_projects.router)
    app.include_router(routes_jobs.router)
    app.include_router(routes_results.router)
    from heritage_nerf.server import routes_measure  # issue 21 (its own line: route modules merge cleanly)
    app.include_router(routes_measure.router)
    from heritage_nerf.server.routes_publish import router as publish_router  # issue 22: publishing
    app.include_router(publish_router)
    from heritage_nerf.server.routes_accounts import router as accounts_router  # issue 30: accounts
    app.include_router(accounts_router)
    from heritage_nerf.server.routes_public import router as public_router  # issue 30: the public page
    app.include_router(public_router)
    add_error_handlers(app, cfg)
    add_links(app)

    @app.get("/api/health", tags=["platform"])
    def health():
        """Liveness, version, queue kind and the number of live workers; a 503 saying why when the
        database cannot be read (a full disk, say): the server still answers."""
        try:
            workers = len(store.live_workers(cfg.lease_seconds))
        except Exception as e:  # noqa: BLE001  (health must answer whatever broke)
            from fastapi.responses import JSONResponse

            from heritage_nerf.server.quotas import is_disk_full

            why = ("the server's disk is full: free space on it" if is_disk_full(e, cfg.data_dir)
                   else "the database cannot be read: see the server's log")
            log.error("health: %s", e)
            return JSONResponse({"ok": False, "version": __version__, "detail": why}, status_code=503)
        return {"ok": True, "version": __version__, "queue": cfg.queue_kind, "workers": workers}

    # the platform web app (web/app, built into server/static): the page at /, its files at /assets
    if (STATIC / "index.html").is_file():
        app.mount("/assets", StaticFiles(directory=STATIC / "assets", check_dir=False), name="app-assets")

    @app.get("/", include_in_schema=False)
    def root(request: Request):
        if (STATIC / "index.html").is_file():
            return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})
        return {"heritage-nerf": __version__, "api": "/docs"}

    app.add_middleware(Guard, platform=platform, max_request_bytes=cfg.limits.max_request_bytes,
                       max_json_bytes=cfg.limits.max_json_bytes)
    app.add_middleware(SecurityHeaders, embed_ancestors=cfg.embed_ancestors)  # outermost: on refusals too
    return app


def add_error_handlers(app: FastAPI, cfg: ServerConfig) -> None:
    """Every error a client sees is ``{"detail": "one readable sentence"}`` without server paths:
    the routes' own messages are scrubbed, and a field that fails validation is named with the
    rule it broke and the value sent (not pydantic's list of dicts)."""
    from fastapi.exceptions import RequestValidationError
    from fastapi.responses import JSONResponse
    from starlette.exceptions import HTTPException as StarletteHTTPException

    from heritage_nerf.server.scrub import scrub_paths

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request, exc):
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        return JSONResponse({"detail": scrub_paths(detail, [cfg.data_dir])}, status_code=exc.status_code,
                            headers=getattr(exc, "headers", None))

    @app.exception_handler(RequestValidationError)
    async def invalid(request, exc):
        parts = []
        for err in exc.errors():
            loc = ".".join(str(x) for x in err.get("loc", ())[1:]) or "body"
            got = err.get("input")
            shown = "" if isinstance(got, (dict, list)) or got is None else f" (got {str(got)[:40]!r})"
            parts.append(f"{loc}: {err.get('msg', 'invalid')}{shown}")
        return JSONResponse({"detail": scrub_paths("; ".join(parts) or "invalid request", [cfg.data_dir])},
                            status_code=422)

    @app.exception_handler(Exception)
    async def failed(request, exc):
        """A defect or a full disk: a sentence, never the traceback (that goes to the server's log)."""
        from heritage_nerf.server.quotas import disk_full_error, is_disk_full

        if is_disk_full(exc, cfg.data_dir):
            e = disk_full_error()
            return JSONResponse({"detail": e.detail}, status_code=e.status_code, headers=e.headers)
        log.error("request %s %s failed", request.method, request.url.path, exc_info=exc)
        return JSONResponse({"detail": "the server failed on this request (it is in the server's log): "
                                       "try again, and report it if it happens again"}, status_code=500)
