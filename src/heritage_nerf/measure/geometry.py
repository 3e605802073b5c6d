"""Lengths, heights and angles between picked points (scene units), as the viewer measures them.

The viewer's measuring tool (web/src) computes the same quantities on the points it picks; these
are the reference (server-side values of saved measurements, benchmarks, exports).
"""

from __future__ import annotations

import numpy as np

KINDS = {"distance": (2, 2), "polyline": (2, None), "height": (1, 1), "angle": (3, 3)}
"""Measurement kind -> (fewest, most) points (``None``: no limit); ``height`` also needs a plane."""


class MeasureError(ValueError):
    """Points that do not make the measurement asked for; the message says what is wrong."""


def _points(points, kind: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise MeasureError(f"{kind}: points must be a list of [x, y, z] (scene units)")
    if not np.isfinite(p).all():
        raise MeasureError(f"{kind}: every coordinate must be a finite number (a point on empty "
                           "sky has no surface under it: pick on the model)")
    lo, hi = KINDS[kind]
    if p.shape[0] < lo or (hi is not None and p.shape[0] > hi):
        want = f"{lo}" if lo == hi else f"at least {lo}"
        raise MeasureError(f"{kind}: needs {want} points, got {p.shape[0]}")
    return p


def distance(a, b) -> float:
    """Straight-line distance between two ``[3]`` points."""
    p = _points([a, b], "distance")
    d = float(np.linalg.norm(p[1] - p[0]))
    if d == 0.0:
        raise MeasureError("distance: the two points are the same point")
    return d


def polyline(points) -> float:
    """Total length of the path through ``points [K, 3]`` in order."""
    p = _points(points, "polyline")
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def plane_from_points(points) -> tuple[np.ndarray, np.ndarray]:
    """``(point [3], unit normal [3])`` of the plane through three ``[3]`` points (normal
    oriented to +z where it is not horizontal-free, so heights above a floor are positive)."""
    p = np.asarray(points, dtype=np.float64)
    if p.shape != (3, 3) or not np.isfinite(p).all():
        raise MeasureError("a ground plane needs three picked points [x, y, z]")
    n = np.cross(p[1] - p[0], p[2] - p[0])
    norm = float(np.linalg.norm(n))
    scale = max(float(np.linalg.norm(p[1] - p[0])), float(np.linalg.norm(p[2] - p[0])), 1e-30)
    if norm < 1e-9 * scale * scale:
        raise MeasureError("the three ground points are on one line: pick three points that span the floor")
    n = n / norm
    if n[2] < 0:
        n = -n
    return p[0], n


def height(point, plane_point, plane_normal) -> float:
    """Signed height of ``point`` above the plane (``plane_normal`` need not be unit)."""
    p = _points([point], "height")[0]
    n = np.asarray(plane_normal, dtype=np.float64)
    if n.shape != (3,) or not np.isfinite(n).all() or np.linalg.norm(n) == 0:
        raise MeasureError("height: the plane normal must be a non-zero [x, y, z]")
    return float((p - np.asarray(plane_point, np.float64)) @ (n / np.linalg.norm(n)))


def angle(a, vertex, b) -> float:
    """Angle at ``vertex`` between the rays to ``a`` and ``b``, degrees in [0, 180]."""
    p = _points([a, vertex, b], "angle")
    u, v = p[0] - p[1], p[2] - p[1]
    nu, nv = np.linalg.norm(u), np.linalg.norm(v)
    if nu == 0 or nv == 0:
        raise MeasureError("angle: an end point is the vertex itself")
    c = float(np.clip(u @ v / (nu * nv), -1.0, 1.0))
    return float(np.degrees(np.arccos(c)))


def measure(kind: str, points, plane: dict | None = None) -> float:
    """The value of a measurement ``kind`` (:data:`KINDS`): scene units, or degrees for angles.
    ``plane``: ``{"point": [3], "normal": [3]}`` for ``height``."""
    if kind not in KINDS:
        raise MeasureError(f"unknown measurement kind {kind!r}; use one of {', '.join(KINDS)}")
    pts = _points(points, kind)
    if kind == "distance":
        return distance(pts[0], pts[1])
    if kind == "polyline":
        return polyline(pts)
    if kind == "angle":
        return angle(pts[0], pts[1], pts[2])
    if not plane or "point" not in plane or "normal" not in plane:
        raise MeasureError("height: give the ground plane as {\"point\": [x, y, z], \"normal\": [x, y, z]}")
    return height(pts[0], plane["point"], plane["normal"])
