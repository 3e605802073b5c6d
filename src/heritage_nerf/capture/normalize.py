"""Fit the SfM (or RGB-D) world into the training cube, and remember how, so scale can be undone.

``x_normalised = s * (R @ x_source + t)``, with

- ``R`` the smallest rotation taking the average camera up (OpenGL +y of each camera) to **+z**
  (the scene's up is +z, as in instant-ngp / nerfstudio captures);
- ``t = -c`` with ``c`` the centre of the robust box (2nd-98th percentile per axis, in the rotated
  frame) of the foreground points: for an object capture the points nearer the cameras' focus than
  the cameras are, otherwise all points (for a room, the box also takes in the camera centres);
- ``s = 1 / h`` with ``h`` the largest half-side of that box, so the foreground spans about
  [-1, 1] on its longest axis; ``aabb`` is the box padded by 10 %, inside the trainer's
  [-1.2, 1.2]^3 cube.

Going back: ``x_source = R^T (x_normalised / s - t)``. For RGB-D the source unit is the metre,
so ``depth_scale = s`` world units per metre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PERCENTILES = (2.0, 98.0)
PAD = 0.1


@dataclass
class Normalization:
    """``x_n = scale * (rotation @ x + translation)``; see the module docstring."""

    scale: float
    rotation: np.ndarray  # [3, 3]
    translation: np.ndarray  # [3]

    def apply_points(self, x: np.ndarray) -> np.ndarray:
        """``[..., 3]`` source points -> normalised points."""
        return self.scale * (np.asarray(x, np.float64) @ self.rotation.T + self.translation)

    def invert_points(self, y: np.ndarray) -> np.ndarray:
        """``[..., 3]`` normalised points -> source points (metres for RGB-D)."""
        return (np.asarray(y, np.float64) / self.scale - self.translation) @ self.rotation

    def apply_c2w(self, c2w: np.ndarray) -> np.ndarray:
        """``[..., 4, 4]`` camera-to-world -> normalised camera-to-world (rotation stays orthonormal)."""
        c2w = np.asarray(c2w, np.float64)
        out = c2w.copy()
        out[..., :3, :3] = self.rotation @ c2w[..., :3, :3]
        out[..., :3, 3] = self.apply_points(c2w[..., :3, 3])
        return out

    def to_json(self, units: str) -> dict:
        return {
            "scale": float(self.scale),
            "translation": [float(v) for v in self.translation],
            "rotation": [[float(v) for v in row] for row in self.rotation],
            "convention": "x_normalised = scale * (rotation @ x_source + translation)",
            "up": "+z",
            "source_units": units,
        }


def rotation_to_z(up: np.ndarray) -> np.ndarray:
    """Smallest rotation ``R`` with ``R @ up/|up| = (0, 0, 1)`` (Rodrigues; 180° about x if ``up = -z``)."""
    u = np.asarray(up, np.float64)
    u = u / np.linalg.norm(u)
    z = np.array([0.0, 0.0, 1.0])
    v, c = np.cross(u, z), float(u @ z)
    if c < -1 + 1e-9:
        return np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def focus_point(centres: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Least-squares nearest point to the optical axes ``centres[i] + a * dirs[i]``.

    Solves ``sum_i (I - d_i d_i^T) p = sum_i (I - d_i d_i^T) o_i``.
    """
    d = dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
    proj = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    a, b = proj.sum(0), np.einsum("nij,nj->i", proj, centres)
    return np.linalg.lstsq(a, b, rcond=None)[0]


FORWARD_MAX_ANGLE = 15.0
"""Degrees: a capture is forward-facing when every camera looks within this angle of the mean
view direction. The forward space is the mean camera's NDC (models/space.NDCSpace), which
covers a little more than that camera's field of view: a camera turned further sees past the
grid's edge (the sceaux castle, photographed along a 50° arc, lost the side of every end view:
13.5 dB held out as forward-facing). LLFF captures turn by a few degrees."""


def guess_kind(c2w: np.ndarray) -> str:
    """``"forward"`` when the cameras look one way (every view direction within
    :data:`FORWARD_MAX_ANGLE` of the mean), ``"object"`` when they look at a common point in
    front of at least 80 % of them, else ``"room"``."""
    centres, dirs = c2w[:, :3, 3], -c2w[:, :3, 2]
    dirs = dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
    mean = dirs.mean(0)
    if len(c2w) < 2:
        return "forward"
    if np.linalg.norm(mean) > 1e-6:
        cos = dirs @ (mean / np.linalg.norm(mean))
        if cos.min() >= np.cos(np.radians(FORWARD_MAX_ANGLE)):
            return "forward"
    p = focus_point(centres, dirs)
    in_front = ((p[None] - centres) * dirs).sum(1) > 0
    return "object" if in_front.mean() >= 0.8 else "room"


def foreground(points: np.ndarray, c2w: np.ndarray, kind: str) -> np.ndarray:
    """Points that make up the region to model: for objects, those nearer the focus than the cameras."""
    if kind != "object" or len(points) < 20:
        return points
    centres = c2w[:, :3, 3]
    p = focus_point(centres, -c2w[:, :3, 2])
    radius = np.median(np.linalg.norm(centres - p, axis=1))
    keep = np.linalg.norm(points - p, axis=1) < radius
    return points[keep] if keep.sum() >= 20 else points


def _robust_box(fg: np.ndarray, cams: np.ndarray, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` of the 2nd-98th percentile box of foreground points ``[P, 3]``; a room's box
    also takes in the camera centres ``[N, 3]`` (the cameras stand inside the region to model)."""
    lo, hi = np.percentile(fg, PERCENTILES, axis=0)
    if kind == "room":
        lo, hi = np.minimum(lo, cams.min(0)), np.maximum(hi, cams.max(0))
    return lo, hi


def point_box(points: np.ndarray, c2w: np.ndarray, kind: str) -> np.ndarray:
    """The scene box ``[2, 3]`` of SfM ``points [P, 3]`` in their own world's axes (no normalisation):
    the robust box of the foreground points padded by ``PAD`` of its largest side on every side, as
    :func:`compute_normalization` makes it (capture/posed: a scene whose poses were given).
    ``c2w``: ``[N, 4, 4]`` OpenGL camera-to-world. Falls back to the camera centres with < 4 points."""
    c2w = np.asarray(c2w, np.float64)
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    if len(pts) < 4:
        pts = c2w[:, :3, 3]
    lo, hi = _robust_box(foreground(pts, c2w, kind), c2w[:, :3, 3], kind)
    pad = PAD * float((hi - lo).max()) / 2.0
    return np.stack([lo - pad, hi + pad])


def compute_normalization(c2w: np.ndarray, points: np.ndarray, kind: str) -> tuple[Normalization, np.ndarray]:
    """Normalisation and the scene ``aabb`` ``[2, 3]`` (normalised world) for cameras and points.

    ``c2w``: ``[N, 4, 4]`` camera-to-world, OpenGL axes, source world. ``points``: ``[P, 3]`` source
    world (sparse SfM points or back-projected depth). Falls back to the camera centres when there
    are fewer than 4 points.
    """
    c2w = np.asarray(c2w, np.float64)
    up = c2w[:, :3, 1].mean(0)
    if np.linalg.norm(up) < 1e-6:  # cameras pointing every way: keep the source up
        up = c2w[0, :3, 1]
    rot = rotation_to_z(up)
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    if len(pts) < 4:
        pts = c2w[:, :3, 3]
    lo, hi = _robust_box(foreground(pts, c2w, kind) @ rot.T, c2w[:, :3, 3] @ rot.T, kind)
    centre = 0.5 * (lo + hi)
    half = float(0.5 * (hi - lo).max())
    if not np.isfinite(half) or half <= 1e-12:
        half = 1.0
    norm = Normalization(scale=1.0 / half, rotation=rot, translation=-centre)
    box = np.stack([lo - centre, hi - centre]) / half
    pad = PAD * float((box[1] - box[0]).max()) / 2.0
    aabb = np.stack([box[0] - pad, box[1] + pad])
    return norm, aabb
