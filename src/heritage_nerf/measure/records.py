"""A saved measurement: checked, its value computed from its points, and written as the export's
``measurements.json`` lists it.

One definition for the platform (``server/routes_measure.py``, measurements in its database) and
for ``hnerf view`` (``viewer/server.py``, a ``measurements.json`` in the asset folder), so a
measurement reads the same wherever it was taken. Errors are :class:`MeasureError` with a
sentence that says what to do; the callers turn them into 422 answers.
"""

from __future__ import annotations

import json
import math

import numpy as np

from heritage_nerf.measure.geometry import MeasureError, height, plane_from_points
from heritage_nerf.measure.geometry import measure as value_of
from heritage_nerf.measure.scale import Scale, format_length

KINDS = ("distance", "polyline", "height", "angle")
MAX_POINTS = 1000
MAX_LABEL = 500


def check_point(v, where: str) -> np.ndarray:
    """``v`` as a ``[3]`` float64 point, or MeasureError naming ``where``."""
    ok = isinstance(v, (list, tuple)) and len(v) == 3 and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
    if not ok or not all(math.isfinite(float(x)) for x in v):
        raise MeasureError(f"{where} must be three finite numbers [x, y, z] in scene units (got "
                           f"{json.dumps(v)[:60]}); a click on empty sky gives no point: pick on the model")
    return np.asarray(v, np.float64)


def evaluate(kind: str, pts: list[np.ndarray], plane: dict | None) -> tuple[float, dict | None]:
    """``(value, plane used)`` of a measurement (heritage_nerf.measure.geometry, the reference
    of web/src/units.ts): a length in scene units (distance, polyline; height signed, positive on
    the side the normal points to) or an angle in degrees. ``pts`` for a height are the ground (1
    point, up from ``plane.normal`` or +z; or 3 points) then the measured point."""
    need = {"distance": "exactly 2", "polyline": "2 or more", "height": "2 (ground point + point, up from "
            "plane.normal or +z) or 4 (3 ground points + point)", "angle": "exactly 3 (the vertex second)"}[kind]
    n = len(pts)
    if not ((kind == "distance" and n == 2) or (kind == "polyline" and n >= 2) or (kind == "height" and n in (2, 4))
            or (kind == "angle" and n == 3)):
        raise MeasureError(f"a {kind} measurement needs {need} points, got {n}")
    if kind != "height":
        return value_of(kind, np.stack(pts)), None
    if n == 4:  # three ground points define the plane (normal turned to +z's side)
        origin, normal = plane_from_points(np.stack(pts[:3]))
    else:
        up = check_point((plane or {}).get("normal", [0.0, 0.0, 1.0]), "plane.normal")
        if not np.linalg.norm(up) > 0:
            raise MeasureError("plane.normal is the zero vector: give the ground's up direction")
        origin, normal = pts[0], up / np.linalg.norm(up)
    return height(pts[-1], origin, normal), {"point": np.asarray(origin).tolist(), "normal": normal.tolist()}


def make_record(body) -> dict:
    """A request body ``{"kind", "points", "plane"?, "label"?}`` -> the stored record ``{"kind",
    "points", "plane", "label", "value"}`` (the value computed here; one sent is ignored)."""
    if not isinstance(body, dict):
        raise MeasureError("send a JSON object {\"kind\": ..., \"points\": [[x, y, z], ...], \"label\": ...}")
    kind = body.get("kind")
    if kind not in KINDS:
        raise MeasureError(f"kind must be one of {', '.join(KINDS)} (got {json.dumps(kind)[:40]})")
    points = body.get("points")
    if not isinstance(points, list) or len(points) > MAX_POINTS:
        raise MeasureError(f"points must be a list of at most {MAX_POINTS} [x, y, z] points in scene units")
    label = body.get("label", "")
    if not isinstance(label, str) or len(label) > MAX_LABEL:
        raise MeasureError(f"label must be text of at most {MAX_LABEL} characters")
    plane = body.get("plane")
    if plane is not None and not (isinstance(plane, dict) and "normal" in plane):
        raise MeasureError("plane must be {\"point\": [x, y, z], \"normal\": [x, y, z]} or left out")
    pts = [check_point(p, f"point {i + 1}") for i, p in enumerate(points)]
    value, used = evaluate(kind, pts, plane)
    return {"kind": kind, "points": [p.tolist() for p in pts], "plane": used, "label": label, "value": value}


def listed(record: dict, scale: Scale) -> dict:
    """A stored record with its unit and readout under ``scale`` (what the API answers and
    ``measurements.json`` holds; other keys, such as ``id`` and ``created``, pass through)."""
    text = f"{record['value']:.1f}°" if record["kind"] == "angle" else format_length(record["value"], scale)
    return {**record, "unit": "degrees" if record["kind"] == "angle" else "units", "text": text}
