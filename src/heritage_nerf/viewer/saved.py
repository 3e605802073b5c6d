"""Measurements saved beside an asset by ``hnerf view``: ``ASSET_DIR/measurements.json``.

The file is a JSON list in the format of the platform's export (``measurements.json`` of an
export zip: kind, points in scene units, plane, label, value, unit, readout text, created), each
entry with an ``id`` as well so that it can be deleted. Values are computed from the points by
heritage_nerf.measure.records, the same code as the platform's; readouts use the asset's scale
(``manifest.json``) as it is when listed.

Every change rewrites the file atomically (a crash leaves the old list or the new one), under a
lock (the server answers requests on threads). A damaged file is never overwritten: the write
is refused with a sentence and the file stays as it was.
"""

from __future__ import annotations

import json
import secrets
import threading
import time
from http import HTTPStatus
from pathlib import Path

from heritage_nerf.files import write_atomic
from heritage_nerf.measure.geometry import MeasureError
from heritage_nerf.measure.records import listed, make_record
from heritage_nerf.measure.scale import UNSCALED, ScaleError, read_scale

ROUTE = "/api/measurements"
FILE = "measurements.json"
MAX_BODY = 256 << 10
MAX_SAVED = 10000
_lock = threading.Lock()


class Refused(Exception):
    """A request the server answers with ``status`` and this sentence (nothing was written)."""

    def __init__(self, status: HTTPStatus, message: str):
        super().__init__(message)
        self.status = status


def _scale(asset_dir: Path):
    try:
        return read_scale(asset_dir)
    except (ScaleError, OSError, ValueError):
        return UNSCALED


def _read(asset_dir: Path) -> list[dict]:
    path = asset_dir / FILE
    if not path.is_file():
        return []
    try:
        items = json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError) as e:
        raise Refused(HTTPStatus.CONFLICT, f"{FILE} in the asset folder cannot be read ({type(e).__name__}): "
                                           "move it aside to start a new list; nothing was changed") from None
    if not isinstance(items, list) or not all(isinstance(m, dict) and "kind" in m and "value" in m for m in items):
        raise Refused(HTTPStatus.CONFLICT, f"{FILE} in the asset folder is not a list of measurements: move it "
                                           "aside to start a new list; nothing was changed")
    return items


def _write(asset_dir: Path, items: list[dict]) -> None:
    try:
        write_atomic(asset_dir / FILE, (json.dumps(items, indent=1) + "\n").encode())
    except OSError as e:
        raise Refused(HTTPStatus.INSUFFICIENT_STORAGE if e.errno == 28 else HTTPStatus.FORBIDDEN,
                      f"cannot write {FILE} in the asset folder ({e.strerror or e}): nothing was saved") from None


def listing(asset_dir: Path, writable: bool) -> dict:
    """``{"writable", "scale", "measurements": [...]}`` (readouts under the asset's scale)."""
    scale = _scale(asset_dir)
    try:
        items = _read(asset_dir)
        problem = None
    except Refused as e:
        items, problem = [], str(e)
    return {"writable": writable and problem is None, "problem": problem, "scale": scale.to_json(),
            "measurements": [listed(m, scale) for m in items]}


def check_write(writable: bool, headers) -> None:
    """Refuse a write when the server is read-only or the request comes from another origin."""
    if not writable:
        raise Refused(HTTPStatus.FORBIDDEN, "this viewer was started with --read-only: measurements are shown, "
                                            "not saved (start hnerf view without --read-only to save them)")
    origin, host = headers.get("Origin"), headers.get("Host")
    if origin is not None and origin.split("://", 1)[-1].rstrip("/") != (host or ""):
        raise Refused(HTTPStatus.FORBIDDEN, "measurements are saved only from the viewer's own page")


def add(asset_dir: Path, body) -> dict:
    """Check and save one measurement (``{"kind", "points", "plane"?, "label"?}``); the saved entry."""
    try:
        record = make_record(body)
    except MeasureError as e:
        raise Refused(HTTPStatus.UNPROCESSABLE_ENTITY, str(e)) from None
    scale = _scale(asset_dir)
    with _lock:
        items = _read(asset_dir)
        if len(items) >= MAX_SAVED:
            raise Refused(HTTPStatus.CONFLICT, f"{MAX_SAVED} measurements are saved already: delete some first")
        entry = listed({"id": secrets.token_hex(6), **record, "created": time.time()}, scale)
        _write(asset_dir, [*items, entry])
    return entry


def delete(asset_dir: Path, mid: str) -> None:
    """Remove the measurement ``mid`` (404 when there is none)."""
    with _lock:
        items = _read(asset_dir)
        keep = [m for m in items if m.get("id") != mid]
        if len(keep) == len(items):
            raise Refused(HTTPStatus.NOT_FOUND, f"no saved measurement {mid[:40]!r}: list them with GET {ROUTE}")
        _write(asset_dir, keep)
