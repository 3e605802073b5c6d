"""Sparse depth from SfM: each image's own track points as depth samples with a confidence weight.

Photo captures have no depth sensor, but every keypoint of a registered image that COLMAP
triangulated is a pixel whose depth is known. For each such observation this module gives

- ``uv``: the keypoint, in pixels of the written image (pixel ``(i, j)`` spans ``[i, i + 1) x
  [j, j + 1)``, so its centre is ``(i + 0.5, j + 0.5)``; COLMAP's keypoints use the same convention);
- ``depth``: the point's z-depth along the camera's viewing axis (OpenGL −z) in the **normalised
  world units** of the written scene, computed from the written (normalised) pose and point, so it
  agrees with ``transform_matrix`` exactly; ``depth_scale`` does not apply to it;
- ``weight`` in (0, 1): how far to trust it (:func:`confidence`).

The weight multiplies two factors:

- the observation's reprojection error ``e`` (pixels, this keypoint against the projection of its
  point through the written intrinsics and distortion): ``1 / (1 + (e / SIGMA_PX)^2)``, a Cauchy
  kernel. COLMAP keeps observations up to 4 px; a Gaussian ``exp(-(e/σ)^2)`` would all but erase
  the 1.5–3 px ones that are still mostly right, while the Cauchy kernel halves the weight at 1 px
  and keeps 1/17 at 4 px;
- the point's track length ``L`` (images that see it): ``1 - 1 / L``. A two-view point rests on a
  single baseline (0.5); each further view adds a constraint (0.67, 0.75, ... towards 1).

All arrays are numpy; nothing here reads or writes files (the writer stores the result).
"""

from __future__ import annotations

import numpy as np

SIGMA_PX = 1.0  # reprojection error (pixels) at which the error factor of the weight is 1/2
GL_TO_CV = np.array([1.0, -1.0, -1.0])  # OpenGL camera axes (y up, looks along -z) -> OpenCV


def camera_points(c2w: np.ndarray, points: np.ndarray) -> np.ndarray:
    """World points ``[M, 3]`` -> camera coordinates ``[M, 3]`` in OpenCV axes (x right, y down, z forward).

    ``c2w``: ``[4, 4]`` camera-to-world in OpenGL axes (as written in ``transforms.json``). The
    third coordinate is the z-depth: positive in front of the camera.
    """
    c2w = np.asarray(c2w, np.float64)
    rel = np.asarray(points, np.float64).reshape(-1, 3) - c2w[:3, 3]
    return (rel @ c2w[:3, :3]) * GL_TO_CV  # R^T (X - o), row-vector form


def project(cam: np.ndarray, camera: dict) -> np.ndarray:
    """OpenCV projection of camera-space points ``[M, 3]`` (z > 0) to pixels ``[M, 2]``.

    ``camera``: ``fl_x, fl_y, cx, cy`` and ``k1, k2, p1, p2`` (the ``transforms.json`` keys). With
    ``x, y = X/Z, Y/Z`` and ``r² = x² + y²``: ``x' = x (1 + k1 r² + k2 r⁴) + 2 p1 x y + p2 (r² + 2 x²)``,
    ``y' = y (1 + k1 r² + k2 r⁴) + p1 (r² + 2 y²) + 2 p2 x y``, ``u = fx x' + cx``, ``v = fy y' + cy``
    (COLMAP's OPENCV model; the simpler models are its special cases).
    """
    cam = np.asarray(cam, np.float64).reshape(-1, 3)
    x, y = cam[:, 0] / cam[:, 2], cam[:, 1] / cam[:, 2]
    k1, k2, p1, p2 = (float(camera.get(k, 0.0)) for k in ("k1", "k2", "p1", "p2"))
    r2 = x * x + y * y
    radial = 1.0 + k1 * r2 + k2 * r2 * r2
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([float(camera["fl_x"]) * xd + float(camera["cx"]),
                     float(camera["fl_y"]) * yd + float(camera["cy"])], 1)


def confidence(error_px: np.ndarray, track_length: np.ndarray, sigma: float = SIGMA_PX) -> np.ndarray:
    """Weight ``[M]`` in (0, 1): ``1 / (1 + (e / sigma)^2) * (1 - 1 / L)`` (see the module docstring).

    ``error_px``: ``[M]`` reprojection error of each observation (pixels); ``track_length``: ``[M]``
    number of images that observe its point (at least 2 for a triangulated point).
    """
    e = np.asarray(error_px, np.float64) / sigma
    length = np.maximum(np.asarray(track_length, np.float64), 1.0)
    return 1.0 / (1.0 + e * e) * (1.0 - 1.0 / length)


def frame_sparse_depth(c2w: np.ndarray, camera: dict, xy: np.ndarray, points: np.ndarray,
                       point_index: np.ndarray, track_lengths: np.ndarray) -> dict[str, np.ndarray]:
    """The sparse depth samples of one image.

    Args:
        c2w: ``[4, 4]`` normalised camera-to-world, OpenGL axes (the frame's ``transform_matrix``).
        camera: the frame's intrinsics (``fl_x, fl_y, cx, cy, w, h, k1, k2, p1, p2``).
        xy: ``[M, 2]`` the image's keypoints that have a 3D point (pixels, centre at +0.5).
        points: ``[P, 3]`` every SfM point in the normalised world.
        point_index: ``[M]`` row in ``points`` of each keypoint's point.
        track_lengths: ``[P]`` images observing each point.

    Returns ``{"uv" [K, 2] float32, "depth" [K] float32, "weight" [K] float32, "error" [K] float32
    (pixels), "track_length" [K] int32, "point_index" [K] int32}``: the observations in front of
    the camera and inside the image (``K <= M``; an SfM point is never behind a camera that sees
    it, so this only drops degenerate ones).
    """
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    idx = np.asarray(point_index, np.int64).reshape(-1)
    cam = camera_points(c2w, np.asarray(points, np.float64)[idx])
    w, h = float(camera["w"]), float(camera["h"])
    keep = (cam[:, 2] > 1e-9) & np.isfinite(cam).all(1)
    keep &= (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)
    cam, xy, idx = cam[keep], xy[keep], idx[keep]
    err = np.linalg.norm(project(cam, camera) - xy, axis=1) if len(cam) else np.zeros(0)
    tracks = np.asarray(track_lengths, np.int64)[idx]
    return {
        "uv": xy.astype(np.float32),
        "depth": cam[:, 2].astype(np.float32),
        "weight": confidence(err, tracks).astype(np.float32),
        "error": err.astype(np.float32),
        "track_length": tracks.astype(np.int32),
        "point_index": idx.astype(np.int32),
    }


def summary(counts: list[int]) -> dict:
    """Report entry for the per-image sample counts: total, min, median, max."""
    c = np.asarray(counts, np.int64)
    if not len(c):
        return {"images": 0, "total": 0}
    return {"images": int(len(c)), "total": int(c.sum()), "min": int(c.min()),
            "median": float(np.median(c)), "max": int(c.max())}
