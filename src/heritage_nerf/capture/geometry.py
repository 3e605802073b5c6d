"""Pose conventions, camera-model parameters and similarity alignment (numpy, no I/O).

Conventions: COLMAP stores world-to-camera in OpenCV camera axes (x right, y down, looking along +z).
The scene contract wants camera-to-world in OpenGL camera axes (x right, y up, looking along -z):
``c2w_gl = inv(w2c_cv) @ diag(1, -1, -1, 1)`` (reference §3: invert, then flip y and z).
"""

from __future__ import annotations

import numpy as np

FLIP_YZ = np.diag([1.0, -1.0, -1.0, 1.0])


def w2c_opencv_to_c2w_opengl(w2c: np.ndarray) -> np.ndarray:
    """``[..., 3|4, 4]`` world-to-camera (OpenCV axes) -> ``[..., 4, 4]`` camera-to-world (OpenGL axes).

    With ``w2c = [R | t]``: ``c2w = [[R^T, -R^T t], [0, 1]] @ diag(1, -1, -1, 1)``; the camera centre
    is ``-R^T t`` and the camera's OpenGL +y (up) is ``-R^T[:, 1]``.
    """
    w2c = np.asarray(w2c, dtype=np.float64)
    r, t = w2c[..., :3, :3], w2c[..., :3, 3]
    rt = np.swapaxes(r, -1, -2)
    c2w = np.zeros(w2c.shape[:-2] + (4, 4))
    c2w[..., :3, :3] = rt
    c2w[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t)
    c2w[..., 3, 3] = 1.0
    return c2w @ FLIP_YZ


def c2w_opencv_to_opengl(c2w: np.ndarray) -> np.ndarray:
    """Camera-to-world with OpenCV camera axes -> OpenGL camera axes (negate the y and z columns)."""
    c2w = np.asarray(c2w, dtype=np.float64)
    out = np.zeros(c2w.shape[:-2] + (4, 4))
    out[..., :3, :] = c2w[..., :3, :]
    out[..., 3, 3] = 1.0
    return out @ FLIP_YZ


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = True) -> tuple[float, np.ndarray, np.ndarray]:
    """Similarity ``(s, R, t)`` minimising ``sum_i |dst_i - (s R src_i + t)|^2`` (Umeyama 1991).

    ``src, dst``: ``[N, 3]`` corresponding points, N >= 3 not collinear. With ``S = U D V^T`` the SVD of
    the cross-covariance ``dst_c^T src_c / N`` and ``E = diag(1, 1, det(U V^T))`` (no reflection):
    ``R = U E V^T``, ``s = tr(D E) / var(src)``, ``t = mean(dst) - s R mean(src)``.
    """
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[0] < 3:
        raise ValueError(f"umeyama needs two [N>=3, D] arrays of one shape, got {src.shape}, {dst.shape}")
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / src.shape[0]
    u, d, vt = np.linalg.svd(cov)
    e = np.eye(src.shape[1])
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        e[-1, -1] = -1.0
    r = u @ e @ vt
    var_s = (xs**2).sum(1).mean()
    s = float(np.trace(np.diag(d) @ e) / var_s) if with_scale else 1.0
    t = mu_d - s * r @ mu_s
    return s, r, t


def camera_intrinsics(model: str, params, width: int, height: int) -> dict:
    """COLMAP camera model + params -> transforms.json intrinsics (pixels) and OpenCV distortion.

    OPENCV: (fx, fy, cx, cy, k1, k2, p1, p2); SIMPLE_RADIAL: (f, cx, cy, k) -> k1 = k;
    RADIAL: (f, cx, cy, k1, k2); PINHOLE: (fx, fy, cx, cy); SIMPLE_PINHOLE: (f, cx, cy).
    Missing distortion terms are 0.
    """
    p = [float(v) for v in params]
    if model == "OPENCV":
        fx, fy, cx, cy, k1, k2, p1, p2 = p
    elif model == "SIMPLE_RADIAL":
        (f, cx, cy, k1), k2, p1, p2 = p, 0.0, 0.0, 0.0
        fx = fy = f
    elif model == "RADIAL":
        (f, cx, cy, k1, k2), p1, p2 = p, 0.0, 0.0
        fx = fy = f
    elif model == "PINHOLE":
        (fx, fy, cx, cy), k1, k2, p1, p2 = p, 0.0, 0.0, 0.0, 0.0
    elif model == "SIMPLE_PINHOLE":
        (f, cx, cy), k1, k2, p1, p2 = p, 0.0, 0.0, 0.0, 0.0
        fx = fy = f
    else:
        raise ValueError(f"camera model {model} has no OpenCV (k1, k2, p1, p2) equivalent")
    return {
        "camera_model": model, "fl_x": fx, "fl_y": fy, "cx": cx, "cy": cy, "w": int(width), "h": int(height),
        "k1": k1, "k2": k2, "p1": p1, "p2": p2,
    }


def camera_params_string(model: str, focal: float, width: int, height: int) -> str:
    """Initial COLMAP params for ``model``: focal ``focal``, principal point at the centre, no distortion."""
    cx, cy = width / 2.0, height / 2.0
    layout = {
        "OPENCV": [focal, focal, cx, cy, 0, 0, 0, 0],
        "SIMPLE_RADIAL": [focal, cx, cy, 0],
        "RADIAL": [focal, cx, cy, 0, 0],
        "PINHOLE": [focal, focal, cx, cy],
        "SIMPLE_PINHOLE": [focal, cx, cy],
    }[model]
    return ",".join(f"{v:.6g}" for v in layout)
