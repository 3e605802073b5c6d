"""Camera paths: the JSON format of docs/camera-path.md, shared with the web viewer.

The same maths as ``web/src/camera-path.ts`` (the browser test checks that they agree):

- positions: cubic Hermite in time with Catmull-Rom finite-difference tangents
  ``m_k = (p_{k+1} - p_{k-1}) / (t_{k+1} - t_{k-1})``, one-sided at the ends
  (``m_0 = (p_1 - p_0) / (t_1 - t_0)``); evenly spaced keyframes give the uniform Catmull-Rom
  spline with reflected end points;
- orientation: shortest-arc slerp of the two keyframes around ``t``; ``fovY``: linear;
- frame ``i`` of ``N = max(1, round(duration * fps))`` is at ``t_i = duration * i / (N - 1)``.

Quaternions are ``[x, y, z, w]`` of the camera-to-world rotation (OpenGL axes: x right, y up,
looking along -z), as three.js stores them. Pure Python + numpy; only :meth:`CameraPath.cameras`
touches torch.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMAT = "heritage-nerf-camera-path"
VERSION = 1
INTERPOLATION = "catmull-rom"


class CameraPathError(ValueError):
    """A camera path that cannot be read; the message says which field and why."""


@dataclass
class Keyframe:
    time: float
    """Seconds from the start, in ``[0, duration]``."""
    position: np.ndarray
    """``[3]`` camera centre, world units."""
    quaternion: np.ndarray
    """``[4]`` unit ``(x, y, z, w)`` camera-to-world rotation."""
    fov_y: float
    """Vertical field of view, degrees."""


@dataclass
class CameraPath:
    keyframes: list[Keyframe]
    fps: float = 30.0
    duration: float = 5.0
    width: int | None = None
    height: int | None = None
    extra: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return max(1, int(round(self.duration * self.fps)))

    def frame_times(self) -> np.ndarray:
        """``[N]`` seconds of every frame (first at 0, last at ``duration``)."""
        n = self.num_frames
        if n == 1:
            return np.zeros(1)
        return self.duration * np.arange(n, dtype=np.float64) / (n - 1)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, float]:
        """``(position [3], quaternion [4] (x, y, z, w), fov_y degrees)`` at time ``t``."""
        return sample(self.keyframes, t)

    def c2w(self, t: float) -> np.ndarray:
        """``[4, 4]`` float64 camera-to-world at time ``t``."""
        pos, q, _ = self.sample(t)
        m = np.eye(4)
        m[:3, :3] = quat_to_matrix(q)
        m[:3, 3] = pos
        return m

    def cameras(self, width: int | None = None, height: int | None = None) -> list:
        """One :class:`~heritage_nerf.models.views.Camera` per frame, ``width x height`` pixels
        (default: the path's), square pixels, principal point at the centre."""
        import torch

        from heritage_nerf.models.views import Camera

        w, h = int(width or self.width or 0), int(height or self.height or 0)
        if w <= 0 or h <= 0:
            raise CameraPathError("the camera path gives no width/height: pass them")
        out = []
        for t in self.frame_times():
            _, _, fov = self.sample(float(t))
            fy = h / (2.0 * math.tan(math.radians(fov) / 2.0))
            out.append(Camera(torch.from_numpy(self.c2w(float(t))).float(),
                              torch.tensor([fy, fy, w / 2.0, h / 2.0], dtype=torch.float32), w, h))
        return out

    def to_json(self) -> dict:
        d = {"format": FORMAT, "version": VERSION, "fps": self.fps, "duration": self.duration}
        if self.width:
            d["width"] = self.width
        if self.height:
            d["height"] = self.height
        d["interpolation"] = INTERPOLATION
        d["keyframes"] = [{"time": k.time, "position": [float(x) for x in k.position],
                           "quaternion": [float(x) for x in k.quaternion], "fovY": k.fov_y}
                          for k in self.keyframes]
        return d

    def save(self, path) -> Path:
        from heritage_nerf.files import write_atomic

        return write_atomic(path, (json.dumps(self.to_json(), indent=2) + "\n").encode())


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _vector(x, n: int, where: str) -> np.ndarray:
    if not isinstance(x, (list, tuple)) or len(x) != n or not all(_finite(v) for v in x):
        raise CameraPathError(f"{where} must be a list of {n} numbers")
    return np.array(x, dtype=np.float64)


def parse_camera_path(d) -> CameraPath:
    """Validate a parsed camera-path JSON object (see docs/camera-path.md)."""
    if not isinstance(d, dict):
        raise CameraPathError("a camera path is a JSON object")
    if d.get("format") != FORMAT:
        raise CameraPathError(f'format must be "{FORMAT}"')
    if d.get("version") != VERSION:
        raise CameraPathError(f"version {d.get('version')} is not supported (this hnerf reads {VERSION})")
    fps, duration = d.get("fps"), d.get("duration")
    if not _finite(fps) or fps <= 0:
        raise CameraPathError("fps must be a positive number")
    if not _finite(duration) or duration <= 0:
        raise CameraPathError("duration must be a positive number (seconds)")
    interp = d.get("interpolation", INTERPOLATION)
    if interp != INTERPOLATION:
        raise CameraPathError(f'interpolation "{interp}" is not supported ({INTERPOLATION})')
    size = {}
    for k in ("width", "height"):
        v = d.get(k)
        if v is not None and not (isinstance(v, int) and not isinstance(v, bool) and v > 0):
            raise CameraPathError(f"{k} must be a positive integer")
        size[k] = v
    kfs = d.get("keyframes")
    if not isinstance(kfs, list) or not kfs:
        raise CameraPathError("keyframes must be a non-empty list")
    out = []
    for i, k in enumerate(kfs):
        where = f"keyframes[{i}]"
        if not isinstance(k, dict):
            raise CameraPathError(f"{where} must be an object")
        t = k.get("time")
        if not _finite(t) or t < 0 or t > duration + 1e-9:
            raise CameraPathError(f"{where}.time must be a number of seconds in [0, duration]")
        q = _vector(k.get("quaternion"), 4, f"{where}.quaternion")
        n = float(np.sqrt((q * q).sum()))
        if n < 1e-8:
            raise CameraPathError(f"{where}.quaternion must not be zero")
        fov = k.get("fovY")
        if not _finite(fov) or not 0 < fov < 180:
            raise CameraPathError(f"{where}.fovY must be in (0, 180) degrees")
        out.append(Keyframe(float(t), _vector(k.get("position"), 3, f"{where}.position"), q / n, float(fov)))
    for i in range(1, len(out)):
        if not out[i].time > out[i - 1].time:
            raise CameraPathError(f"keyframe times must increase (keyframes[{i}])")
    known = {"format", "version", "fps", "duration", "width", "height", "interpolation", "keyframes"}
    return CameraPath(out, float(fps), float(duration), size["width"], size["height"],
                      {k: v for k, v in d.items() if k not in known})


def load_camera_path(path) -> CameraPath:
    """Read and validate a camera-path JSON file (:class:`CameraPathError` with the reason)."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise CameraPathError(f"{p}: no such file") from None
    except OSError as e:
        raise CameraPathError(f"{p}: cannot read ({e.strerror})") from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise CameraPathError(f"{p} is not valid JSON ({e})") from None
    try:
        return parse_camera_path(d)
    except CameraPathError as e:
        raise CameraPathError(f"{p}: {e}") from None


def slerp(a: np.ndarray, b: np.ndarray, u: float) -> np.ndarray:
    """Shortest-arc spherical interpolation of unit quaternions ``(x, y, z, w)``."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    dot = float((a * b).sum())
    if dot < 0:
        b, dot = -b, -dot
    if dot > 0.9995:
        wa, wb = 1.0 - u, u
    else:
        theta = math.acos(min(1.0, dot))
        s = math.sin(theta)
        wa, wb = math.sin((1 - u) * theta) / s, math.sin(u * theta) / s
    q = wa * a + wb * b
    return q / math.sqrt(float((q * q).sum()))


def _tangent(kf: list[Keyframe], k: int) -> np.ndarray:
    lo, hi = max(0, k - 1), min(len(kf) - 1, k + 1)
    return (kf[hi].position - kf[lo].position) / (kf[hi].time - kf[lo].time)


def sample(kf: list[Keyframe], t: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Pose at time ``t`` of keyframes ``kf`` (clamped to the first and last)."""
    last = len(kf) - 1
    if len(kf) == 1 or t <= kf[0].time:
        k = kf[0]
        return k.position.copy(), k.quaternion.copy(), k.fov_y
    if t >= kf[last].time:
        k = kf[last]
        return k.position.copy(), k.quaternion.copy(), k.fov_y
    i = 0
    while i < last - 1 and t >= kf[i + 1].time:
        i += 1
    a, b = kf[i], kf[i + 1]
    h = b.time - a.time
    u = (t - a.time) / h
    u2, u3 = u * u, u * u * u
    h00, h10 = 2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u
    h01, h11 = -2 * u3 + 3 * u2, u3 - u2
    pos = h00 * a.position + h10 * h * _tangent(kf, i) + h01 * b.position + h11 * h * _tangent(kf, i + 1)
    return pos, slerp(a.quaternion, b.quaternion, u), a.fov_y + u * (b.fov_y - a.fov_y)


def quat_to_matrix(q) -> np.ndarray:
    """``[3, 3]`` rotation of the unit quaternion ``(x, y, z, w)``."""
    x, y, z, w = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(m) -> np.ndarray:
    """Unit quaternion ``(x, y, z, w)`` (``w >= 0``) of a ``[3, 3]`` rotation matrix."""
    m = np.asarray(m, np.float64)[:3, :3]
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2 * math.sqrt(tr + 1)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2 * math.sqrt(1 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2 * math.sqrt(1 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2 * math.sqrt(1 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def keyframe_from_c2w(time: float, c2w, fov_y: float) -> Keyframe:
    """A keyframe at ``time`` for the camera-to-world matrix ``c2w`` ([4, 4] or [3, 4])."""
    m = np.asarray(c2w, np.float64)
    return Keyframe(float(time), m[:3, 3].copy(), matrix_to_quat(m[:3, :3]), float(fov_y))


def orbit_path(centre, radius: float, elevation: float, *, seconds: float = 4.0, fps: float = 30.0,
               keyframes: int = 9, fov_y: float = 40.0, up=(0.0, 0.0, 1.0), width: int | None = None,
               height: int | None = None) -> CameraPath:
    """One turn around ``centre`` at ``radius`` and ``elevation`` above it (along ``up``), looking
    at it; the first and last keyframes coincide. A handy default path for tests and demos."""
    c = np.asarray(centre, np.float64)
    upv = np.asarray(up, np.float64) / np.linalg.norm(up)
    a = np.cross(upv, [1.0, 0, 0] if abs(upv[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(upv, a)
    kfs = []
    n = max(keyframes, 2)
    for i in range(n):
        ang = 2 * math.pi * i / (n - 1)
        eye = c + radius * (math.cos(ang) * a + math.sin(ang) * b) + elevation * upv
        kfs.append(keyframe_from_c2w(seconds * i / (n - 1), look_at(eye, c, upv), fov_y))
    return CameraPath(kfs, fps, seconds, width, height)


def look_at(eye, target, up) -> np.ndarray:
    """``[4, 4]`` camera-to-world (OpenGL axes) at ``eye`` looking at ``target``."""
    eye, target, up = (np.asarray(v, np.float64) for v in (eye, target, up))
    z = eye - target
    z /= np.linalg.norm(z)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, eye
    return m
