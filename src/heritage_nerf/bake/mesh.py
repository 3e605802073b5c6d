"""The binary mesh of one atlas page (asset format 2): shared corner positions and 4 indices per quad.

Layout of ``shape{i}.mesh.bin`` (little-endian, no header; the counts are the manifest page's
``vertices`` and ``quads``)::

    float32 [vertices, 3]   world positions, each distinct corner once (neighbouring quads
                            share the grid vertex between them)
    uint32  [quads, 4]      0-based position index of the corners V00, V10, V11, V01 of each quad,
                            in atlas order (quad k of the page owns patch k, see bake/atlas)

No UVs are stored: quad k's corner ``(s, t)`` gets the UV of the manifest's ``uv`` rule at the
patch origin ``x0 = (k mod cols) P``, ``y0 = (k div cols) P`` with ``cols = width / P``
(:func:`heritage_nerf.bake.atlas.corner_uvs`). Triangles are ``T0 = (V00, V10, V11)``,
``T1 = (V00, V11, V01)`` as in the OBJ of format 1. Per quad this is 16 bytes plus about one
shared position (12), against about 190 bytes of OBJ text, so a real scene's mesh is a sixth of
what it was and the textures dominate the asset.
"""

from __future__ import annotations

import numpy as np

POSITION_DTYPE = np.dtype("<f4")
INDEX_DTYPE = np.dtype("<u4")


def mesh_bytes(positions: np.ndarray) -> tuple[bytes, int]:
    """Encode one page.

    Args:
        positions: ``[n, 4, 3]`` world positions of the corners V00, V10, V11, V01 of each quad.
    Returns: ``(bytes, vertices)``: the file's bytes and how many distinct positions it holds.
    """
    n = positions.shape[0]
    if positions.shape != (n, 4, 3):
        raise ValueError(f"positions [n, 4, 3] expected, got {positions.shape}")
    if n == 0:
        return b"", 0
    # dedupe on the float32 values that are written, so equal corners stay one vertex
    flat = np.ascontiguousarray(positions.reshape(-1, 3), dtype=POSITION_DTYPE)
    unique, inverse = np.unique(flat, axis=0, return_inverse=True)
    if len(unique) > np.iinfo(INDEX_DTYPE).max:
        raise ValueError(f"{len(unique)} vertices do not fit uint32 indices")
    index = inverse.reshape(n, 4).astype(INDEX_DTYPE)
    return unique.astype(POSITION_DTYPE).tobytes() + index.tobytes(), int(len(unique))


def parse_mesh(data: bytes, quads: int, vertices: int, where: str = "mesh") -> np.ndarray:
    """Decode one page's mesh into ``[quads, 4, 3]`` float64 corner positions.

    Raises ``ValueError`` (its message names ``where``) when the size does not match the counts,
    an index is out of range or a position is not finite.
    """
    quads, vertices = int(quads), int(vertices)
    want = vertices * 3 * POSITION_DTYPE.itemsize + quads * 4 * INDEX_DTYPE.itemsize
    if quads < 0 or vertices < 0 or len(data) != want:
        raise ValueError(f"{where} has {len(data)} bytes; {vertices} vertices and {quads} quads need {want}"
                         " (a truncated or foreign file: bake the asset again)")
    split = vertices * 3 * POSITION_DTYPE.itemsize
    v = np.frombuffer(data, POSITION_DTYPE, count=vertices * 3).reshape(vertices, 3).astype(np.float64)
    index = np.frombuffer(data, INDEX_DTYPE, count=quads * 4, offset=split).reshape(quads, 4)
    if index.size and int(index.max()) >= vertices:
        raise ValueError(f"{where}: corner index {int(index.max())} out of range ({vertices} vertices)")
    if not np.isfinite(v).all():
        raise ValueError(f"{where}: a position is not finite")
    return v[index]
