"""Wavefront OBJ of one atlas page: positions, UVs and two triangles per quad, as bytes.

Layout (what :func:`heritage_nerf.render.asset.parse_obj` and the viewer read): quad ``q`` of the
page owns vertices ``4q+1 .. 4q+4`` (1-based, OBJ) = its corners V00, V10, V11, V01 in world
units, with UVs of the same indices; its faces are ``T0 = (V00, V10, V11)`` and
``T1 = (V00, V11, V01)`` (the training diagonal), written ``f a/a b/b c/c``. No normals:
quads are two-sided (the viewer must not cull back faces).
"""

from __future__ import annotations

import io

import numpy as np

POSITION_FORMAT = "%.6f"
UV_FORMAT = "%.7f"


def quad_faces(n_quads: int) -> np.ndarray:
    """``[2 n, 3]`` int64 0-based vertex indices of the triangles T0, T1 of each quad, in order."""
    base = 4 * np.arange(n_quads, dtype=np.int64)[:, None]
    t0 = base + np.array([0, 1, 2])
    t1 = base + np.array([0, 2, 3])
    return np.stack([t0, t1], axis=1).reshape(-1, 3)


def obj_bytes(positions: np.ndarray, uvs: np.ndarray, header: list[str] | None = None) -> bytes:
    """Encode one page.

    Args:
        positions: ``[n, 4, 3]`` world positions of the corners V00, V10, V11, V01 of each quad.
        uvs: ``[n, 4, 2]`` their texture coordinates (see bake/atlas).
        header: comment lines written first (``# `` added).
    Returns: the OBJ file's bytes (ASCII, ``\\n`` line ends).
    """
    n = positions.shape[0]
    if positions.shape != (n, 4, 3) or uvs.shape != (n, 4, 2):
        raise ValueError(f"positions [n, 4, 3] and uvs [n, 4, 2] expected, got {positions.shape}, {uvs.shape}")
    buf = io.StringIO()
    for line in header or []:
        buf.write(f"# {line}\n")
    if n:
        np.savetxt(buf, positions.reshape(-1, 3), fmt="v " + " ".join([POSITION_FORMAT] * 3))
        np.savetxt(buf, uvs.reshape(-1, 2), fmt="vt " + " ".join([UV_FORMAT] * 2))
        f = quad_faces(n) + 1
        np.savetxt(buf, np.repeat(f, 2, axis=1), fmt="f %d/%d %d/%d %d/%d")
    return buf.getvalue().encode("ascii")
