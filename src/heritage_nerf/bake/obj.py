"""Wavefront OBJ of one atlas page: positions, UVs and two triangles per quad, as bytes.

The page geometry of asset format 1 (format 2 stores bake/mesh instead); still what the
MobileNeRF export writes. Layout (what :func:`heritage_nerf.render.asset.parse_obj` reads): each distinct
corner position is written once (neighbouring quads share the grid vertex between them), while
every quad owns 4 UVs ``4q+1 .. 4q+4`` (1-based, OBJ) for its corners V00, V10, V11, V01; its
faces are ``T0 = (V00, V10, V11)`` and ``T1 = (V00, V11, V01)`` (the training diagonal), written
``f p/u p/u p/u`` with position and UV indices. No normals: quads are two-sided (the viewer must
not cull back faces). Sharing positions makes the file about a third smaller.
"""

from __future__ import annotations

import io

import numpy as np

POSITION_FORMAT = "%.5f"  # 1e-5 world units: far below a texel
UV_FORMAT = "%.6f"  # 1e-6 of a page of at most 4096 texels: < 1/200 texel


def quad_faces(n_quads: int) -> np.ndarray:
    """``[2 n, 3]`` int64 0-based vertex indices of the triangles T0, T1 of each quad, in order."""
    base = 4 * np.arange(n_quads, dtype=np.int64)[:, None]
    t0 = base + np.array([0, 1, 2])
    t1 = base + np.array([0, 2, 3])
    return np.stack([t0, t1], axis=1).reshape(-1, 3)


def obj_bytes(positions: np.ndarray, uvs: np.ndarray, header: list[str] | None = None,
              position_format: str = POSITION_FORMAT) -> bytes:
    """Encode one page.

    Args:
        positions: ``[n, 4, 3]`` world positions of the corners V00, V10, V11, V01 of each quad.
        uvs: ``[n, 4, 2]`` their texture coordinates (see bake/atlas).
        header: comment lines written first (``# `` added).
        position_format: printf format of one coordinate.
    Returns: the OBJ file's bytes (ASCII, ``\\n`` line ends).
    """
    n = positions.shape[0]
    if positions.shape != (n, 4, 3) or uvs.shape != (n, 4, 2):
        raise ValueError(f"positions [n, 4, 3] and uvs [n, 4, 2] expected, got {positions.shape}, {uvs.shape}")
    buf = io.StringIO()
    for line in header or []:
        buf.write(f"# {line}\n")
    if n:
        unique, inverse = np.unique(positions.reshape(-1, 3), axis=0, return_inverse=True)
        np.savetxt(buf, unique, fmt="v " + " ".join([position_format] * 3))
        np.savetxt(buf, uvs.reshape(-1, 2), fmt="vt " + " ".join([UV_FORMAT] * 2))
        corners = quad_faces(n)  # [2n, 3] indices of (quad, corner) = UV indices
        pos = inverse.reshape(-1)[corners]
        f = np.stack([pos, corners], axis=-1).reshape(-1, 6) + 1
        np.savetxt(buf, f, fmt="f %d/%d %d/%d %d/%d")
    return buf.getvalue().encode("ascii")
