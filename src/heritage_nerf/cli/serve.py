"""``hnerf serve``: the platform's HTTP app and N worker processes; prints the URL; Ctrl-C stops all."""

from __future__ import annotations

import socket
import sys

from heritage_nerf.cli.errors import UsageError


def add_common(p) -> None:
    """Options ``serve`` and ``worker`` share."""
    p.add_argument("--data-dir", default="./heritage-data",
                   help="database, queue and project files (default ./heritage-data; a shared "
                        "filesystem when workers run on other machines)")
    p.add_argument("--queue", default="", metavar="URL",
                   help="redis://HOST:PORT/DB for workers on several machines (default: SQLite in the data dir)")
    p.add_argument("--heartbeat", type=float, default=5.0, help="seconds between lease renewals (default 5)")
    p.add_argument("--lease", type=float, default=30.0,
                   help="seconds without a heartbeat before a job is re-queued (default 30)")
    p.add_argument("--checkpoint-minutes", type=float, default=1.0,
                   help="training checkpoint interval of platform jobs (default 1, at most 1)")


def register(sub) -> None:
    p = sub.add_parser("serve", help="start the platform: web API and job workers",
                       description="Start the platform's HTTP API (FastAPI on uvicorn) and N worker "
                                   "processes, print the URL and serve until Ctrl-C.")
    add_common(p)
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1; any other needs a token)")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000; 0: any free port)")
    p.add_argument("--workers", type=int, default=1, help="worker processes to start here (default 1; 0: none)")
    p.add_argument("--device", default="auto", help="device of those workers: auto, cpu or cuda")
    p.add_argument("--threads", type=int, default=0, help="torch threads per worker (default: torch's)")
    p.add_argument("--token", default=None, help="access token required on every request")
    p.add_argument("--max-file-mb", type=float, default=2048, help="largest uploaded file (default 2048 MB)")
    p.add_argument("--max-files", type=int, default=1000, help="most files per upload (default 1000)")
    p.add_argument("--max-pixels", type=float, default=64, help="most megapixels per image (default 64)")
    p.add_argument("--project-quota-gb", type=float, default=100,
                   help="most data one project may hold (default 100 GB; 0: no limit)")
    p.add_argument("--total-quota-gb", type=float, default=0,
                   help="most data the data dir may hold (default 0: no limit but the disk's)")
    p.add_argument("--min-free-gb", type=float, default=1,
                   help="free disk space kept for running jobs: uploads are refused below it (default 1 GB)")
    p.add_argument("--max-queued", type=int, default=200,
                   help="most jobs waiting or running at once (default 200; 0: no limit)")
    p.add_argument("--uploads-per-minute", type=int, default=120,
                   help="most upload requests per client address a minute (default 120; 0: no limit)")
    p.add_argument("--embed-ancestors", default="*",
                   help="sites that may frame a page opened with embed=1 (CSP frame-ancestors; default *)")
    p.add_argument("--public-url", default="", metavar="URL",
                   help="the URL the public reaches this server at behind a reverse proxy, e.g. "
                        "https://models.example.org (links, oEmbed, the cookie's Secure flag; docs/deploy.md)")
    p.add_argument("--trusted-proxy", nargs="+", default=[], metavar="IP",
                   help="addresses or networks of reverse proxies whose X-Forwarded-For / -Proto are believed "
                        "(rate limits and logs then count the real client)")
    p.add_argument("--verbose", action="store_true", help="log every request")
    p.set_defaults(func=run)


def config_from(args, **extra):
    from heritage_nerf.server.config import ConfigError, Limits, Quotas, ServerConfig

    limits = Limits()
    if getattr(args, "max_file_mb", None):
        limits.max_file_bytes = int(args.max_file_mb * (1 << 20))
        limits.max_files = args.max_files
        limits.max_pixels = int(args.max_pixels * 1e6)
    gb = 1 << 30
    quotas = Quotas()
    if getattr(args, "project_quota_gb", None) is not None:  # hnerf worker has no such flags
        quotas = Quotas(project_bytes=int(args.project_quota_gb * gb), total_bytes=int(args.total_quota_gb * gb),
                        min_free_bytes=int(args.min_free_gb * gb), max_queued=args.max_queued,
                        uploads_per_minute=args.uploads_per_minute)
        extra.setdefault("embed_ancestors", args.embed_ancestors)
        extra.setdefault("public_url", args.public_url)
        extra.setdefault("trusted_proxies", list(args.trusted_proxy))
    cfg = ServerConfig(data_dir=args.data_dir, queue=args.queue, heartbeat_seconds=args.heartbeat,
                       lease_seconds=args.lease, reap_seconds=min(5.0, args.lease / 2),
                       checkpoint_minutes=args.checkpoint_minutes, limits=limits, quotas=quotas, **extra)
    if not 0 < cfg.checkpoint_minutes <= 1.0:
        raise UsageError("--checkpoint-minutes: give a value in (0, 1]: platform jobs checkpoint at least every minute")
    try:
        cfg.check()
    except ConfigError as e:
        raise UsageError(str(e)) from None
    return cfg


def _free_port(host: str) -> int:
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def run(args) -> int:
    import uvicorn

    from heritage_nerf.server.app import create_app
    from heritage_nerf.server.config import ConfigError
    from heritage_nerf.server.storage import StoreError
    from heritage_nerf.server.worker import Supervisor

    cfg = config_from(args, host=args.host, port=args.port, workers=args.workers, token=args.token)
    generated = cfg.ensure_token()
    port = cfg.port or _free_port(cfg.host)
    try:
        app = create_app(cfg)
    except (StoreError, ConfigError) as e:
        raise UsageError(str(e)) from None
    workers = Supervisor(cfg, cfg.workers, args.device, args.threads)
    shown = f"[{cfg.host}]" if ":" in cfg.host else cfg.host
    print(f"heritage-nerf platform at http://{shown}:{port}/  (API docs: /docs; data: {cfg.data_dir}; "
          f"queue: {cfg.queue_kind}; workers: {cfg.workers})  Ctrl-C to stop", flush=True)
    if generated:
        print(f"access token: {generated}  (send 'Authorization: Bearer TOKEN', or log in at /login)", flush=True)
    n = len(app.state.platform.accounts.users())
    if n:
        print(f"{n} account{'s' if n > 1 else ''}: log in at /login; anonymous visitors see published projects only"
              + (f" (public at {cfg.public_url}/)" if cfg.public_url else ""), flush=True)
    server = uvicorn.Server(uvicorn.Config(app, host=cfg.host, port=port, log_level="info" if args.verbose
                                           else "warning", access_log=args.verbose,
                                           # the client address from X-Forwarded-For only when the peer
                                           # is a trusted proxy (uvicorn would trust 127.0.0.1 by default)
                                           proxy_headers=bool(cfg.trusted_proxies),
                                           forwarded_allow_ips=cfg.trusted_proxies or None,
                                           timeout_graceful_shutdown=5))  # open WebSockets: close them
    try:
        server.run()
    except KeyboardInterrupt:
        pass
    finally:
        workers.stop()
        print("stopped", file=sys.stderr)
    return 0
