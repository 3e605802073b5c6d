"""Settings of the platform server and its workers (one typed dataclass, filled by ``hnerf serve``)."""

from __future__ import annotations

import ipaddress
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

DEFAULT_DATA_DIR = "./heritage-data"
LOOPBACK_NAMES = {"localhost", "127.0.0.1", "::1"}


class ConfigError(ValueError):
    """Settings the server cannot start with; the message says what to change."""


@dataclass
class Limits:
    """What one upload request may hold (exceeding any is refused with 413, nothing stored)."""

    max_file_bytes: int = 2 << 30
    """Largest single file (a video or a zip included)."""
    max_request_bytes: int = 8 << 30
    """Largest whole request (checked from ``Content-Length`` before anything is read)."""
    max_files: int = 1000
    """Most files per request (the entries of a zip count)."""
    max_pixels: int = 64_000_000
    """Most pixels per image (a decompression-bomb guard as well)."""
    max_zip_ratio: float = 100.0
    """Largest uncompressed / compressed size ratio of a zip entry (zip-bomb guard)."""
    max_zip_bytes: int = 8 << 30
    """Largest total uncompressed size of a zip."""
    max_json_bytes: int = 4 << 20
    """Largest body of any request but an upload (metadata, job settings, a camera path)."""


@dataclass
class Quotas:
    """What protects the machine from its users (each refusal a 4xx / 503 whose message the web
    app shows; 0 turns a limit off)."""

    project_bytes: int = 100 << 30
    """Most bytes one project may hold (its uploads and its jobs' outputs): 413 past it."""
    total_bytes: int = 0
    """Most bytes the whole data dir may hold (0: no limit but the disk's): 503 past it."""
    min_free_bytes: int = 1 << 30
    """Free space the data dir's disk keeps: uploads are refused (503) below it, so that running
    jobs can still write their checkpoints."""
    max_queued: int = 200
    """Most jobs waiting or running at once: 503 past it (wait for some to finish)."""
    uploads_per_minute: int = 120
    """Most upload requests per client (address) per minute: 429 with Retry-After past it."""


@dataclass
class ServerConfig:
    """Everything the HTTP app and the workers need; every field has a working default."""

    data_dir: Path = Path(DEFAULT_DATA_DIR)
    """Database, queue and per-project folders (shared by every worker machine)."""
    host: str = "127.0.0.1"
    port: int = 8000
    workers: int = 1
    """Worker processes ``hnerf serve`` starts beside the web process."""
    queue: str = ""
    """``""`` = SQLite queue in the data dir; ``redis://host:port/db`` = Redis."""
    token: str | None = None
    """Required on every request when set (always set when bound beyond loopback)."""
    limits: Limits = field(default_factory=Limits)
    quotas: Quotas = field(default_factory=Quotas)
    embed_ancestors: str = "*"
    """Who may frame a page asked for with ``embed=1`` (a CSP frame-ancestors source list);
    every other page may only be framed by this origin."""
    public_url: str = ""
    """The URL the public reaches this server at behind a reverse proxy (``https://models.example.org``):
    links, oEmbed and the same-origin check use it, and the login cookie is ``Secure`` when it is https."""
    trusted_proxies: list[str] = field(default_factory=list)
    """Addresses (or CIDR networks) of reverse proxies whose ``X-Forwarded-For`` / ``-Proto`` are
    believed: the client address of rate limits and logs comes from them only for these peers."""
    heartbeat_seconds: float = 5.0
    """How often a worker renews the lease of its running job."""
    lease_seconds: float = 30.0
    """A running job whose heartbeat is older than this is re-queued (its worker is gone)."""
    reap_seconds: float = 5.0
    """How often the server looks for stale leases."""
    checkpoint_minutes: float = 1.0
    """Training checkpoint interval of platform jobs (at most the interval lost on a crash)."""

    def __post_init__(self):
        self.data_dir = Path(self.data_dir)

    @property
    def queue_kind(self) -> str:
        return "redis" if self.queue.startswith(("redis://", "rediss://", "unix://")) else "sqlite"

    def check(self) -> None:
        """Raise :class:`ConfigError` for settings that cannot work."""
        if self.queue and self.queue_kind != "redis":
            raise ConfigError(f"--queue {self.queue!r}: give redis://HOST:PORT/DB, or leave it out for "
                              "the SQLite queue in the data dir")
        if self.workers < 0:
            raise ConfigError("--workers must be 0 or more")
        if not 0 <= self.port <= 65535:
            raise ConfigError(f"--port {self.port}: give a port in 0..65535")
        if self.public_url:
            u = urlsplit(self.public_url)
            if u.scheme not in ("http", "https") or not u.netloc or u.path not in ("", "/") or u.query:
                raise ConfigError(f"--public-url {self.public_url!r}: give the scheme and host only, e.g. "
                                  "https://models.example.org (the server must be at the root of that host)")
            self.public_url = f"{u.scheme}://{u.netloc}"
        for p in self.trusted_proxies:
            try:
                ipaddress.ip_network(p, strict=False)
            except ValueError:
                raise ConfigError(f"--trusted-proxy {p!r}: give the proxy's IP address or network "
                                  "(e.g. 127.0.0.1 or 10.0.0.0/8), not a host name") from None
        if self.heartbeat_seconds * 2 > self.lease_seconds:
            raise ConfigError("the lease must be at least twice the heartbeat interval")

    def ensure_token(self) -> str | None:
        """Bound beyond loopback without a token: generate one (the caller prints it). Returns the
        token when one was generated, else None."""
        if self.token or is_loopback(self.host):
            return None
        self.token = secrets.token_urlsafe(24)
        return self.token


def is_loopback(host: str) -> bool:
    """Whether ``host`` only accepts connections from this machine."""
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
