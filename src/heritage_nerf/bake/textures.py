"""Texel patches of kept quads: binary opacity and 8 quantised features at every texel centre.

Texel convention (fixed by the model's quantisation-aware finishing, ``FeatureMesh._texel_points``):
a quad's patch has ``P x P`` texels; texel ``(k, l)`` sits at quad coordinates
``(s, t) = (k / (P-1), l / (P-1))``. Its 3-D point is ``quad_point(corners, s, t)`` (grid units),
its features are those of the cell containing the point (``floor``, clamped to the grid) at the
point's position inside that cell. A hit at ``(s, t)`` reads texel ``(round(s (P-1)), round(t (P-1)))``.

Stored values (reference §2, see docs/asset-format.md):

- binary opacity ``o = alpha_at(cell, frac, h) > 0.5`` (the frozen opacity once frozen);
- features ``q = round(255 * texture_at(h))`` as uint8, ``h`` the interpolated table features;
- ``feat0 = q[0:4]``, ``feat1 = q[4:8]``; empty texels (``o = 0``) are all zero in both; occupied
  texels have ``feat0.R >= 1`` (a quantised 0 of feature 0 is stored as 1: the viewer tells
  occupied from empty by ``R > 0``).
"""

from __future__ import annotations

import io

import numpy as np
import torch

from heritage_nerf.functional import quads


def texel_coords(patch: int, device=None) -> tuple[torch.Tensor, torch.Tensor]:
    """``(s, t)`` ``[P*P]`` float32 quad coordinates of the texel centres, texel ``(k, l)`` at
    flat index ``l * P + k`` (row-major: ``l`` is the image row, ``k`` the column)."""
    m = patch - 1
    r = torch.arange(patch, device=device, dtype=torch.float32)
    ll, kk = torch.meshgrid(r, r, indexing="ij")
    return (kk.reshape(-1) / m, ll.reshape(-1) / m)


def snap(s: torch.Tensor, t: torch.Tensor, patch: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Hit coordinates ``(s, t)`` ``[M]`` -> those of their nearest texel centre (as the model)."""
    m = patch - 1
    return torch.round(s.clamp(0, 1) * m) / m, torch.round(t.clamp(0, 1) * m) / m


def quad_corners(model, quad_ids: torch.Tensor) -> torch.Tensor:
    """``[M, 4, 3]`` grid-unit corners V00, V10, V11, V01 of quads ``quad_ids [M]``."""
    return model.vertices_of(quads.quad_corner_cells(quad_ids, model.res))


def texel_points(model, quad_ids: torch.Tensor, s: torch.Tensor, t: torch.Tensor,
                 corners: torch.Tensor | None = None):
    """Cell and in-cell position of the points at ``(s, t)`` on quads ``quad_ids``.

    Args: ``quad_ids, s, t`` ``[M]`` (``s, t`` already snapped to texel centres); ``corners``
        ``[M, 4, 3]`` their :func:`quad_corners` if already known.
    Returns: ``(cell [M, 3] int64, frac [M, 3])`` -- the inputs of ``model.features``.
    """
    n = model.res
    if corners is None:  # (quad_ids may be None when corners are given)
        corners = quad_corners(model, quad_ids)
    x = quads.quad_point(corners, s, t)
    cijk = x.floor().long().clamp(0, n - 1)
    return cijk, (x - cijk).clamp(0, 1)


def patch_points(model, quad_ids: torch.Tensor, patch: int):
    """Cell and in-cell position of all ``P x P`` texel centres of quads ``quad_ids [Q]``:
    :func:`texel_points` at :func:`texel_coords`, with each quad's corners looked up once.
    Returns ``(cell [Q*P*P, 3] int64, frac [Q*P*P, 3])``, quad-major, texels row-major."""
    pp = patch * patch
    s0, t0 = texel_coords(patch, quad_ids.device)
    Q = quad_ids.shape[0]
    corners = quad_corners(model, quad_ids).repeat_interleave(pp, 0)
    return texel_points(model, None, s0.repeat(Q), t0.repeat(Q), corners)


@torch.no_grad()
def texel_values(model, cell: torch.Tensor, frac: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(occupied [M] bool, features [M, 8] uint8)`` at texel points, exactly as
    ``model.render(..., quantize=True)`` sees them."""
    h = model.features(cell, frac)
    occupied = model.alpha_at(cell, frac, h) > 0.5
    f = model.texture_at(h, quantize=False, pos=cell.to(frac.dtype) + frac)
    return occupied, torch.round(f * 255).clamp(0, 255).to(torch.uint8)


@torch.no_grad()
def bake_patches(model, quad_ids: torch.Tensor, patch: int, chunk: int = 1 << 18,
                 progress=None) -> tuple[torch.Tensor, torch.Tensor]:
    """Texel values of whole patches.

    Args:
        model: the trained FeatureMesh.
        quad_ids: ``[Q]`` int64 quad ids (see functional/quads).
        patch: texels per side ``P``.
        chunk: texel points evaluated at once (memory).
        progress: optional ``progress(done_quads, total_quads)``.
    Returns: ``(occupied [Q, P, P] bool, features [Q, P, P, 8] uint8)``, indexed ``[q, l, k]``
        (row ``l`` <-> ``t``, column ``k`` <-> ``s``), on the CPU.
    """
    dev = model.table.device
    Q, pp = quad_ids.shape[0], patch * patch
    occ = torch.zeros(Q, pp, dtype=torch.bool)
    feats = torch.zeros(Q, pp, 8, dtype=torch.uint8)
    step = max(1, chunk // pp)
    ids = quad_ids.to(dev)
    for a in range(0, Q, step):
        cell, frac = patch_points(model, ids[a:a + step], patch)
        o, f = texel_values(model, cell, frac)
        occ[a:a + step] = o.reshape(-1, pp).cpu()
        feats[a:a + step] = f.reshape(-1, pp, 8).cpu()
        if progress:
            progress(min(Q, a + step), Q)
    return occ.reshape(Q, patch, patch), feats.reshape(Q, patch, patch, 8)


def pack_features(occupied: torch.Tensor, features: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """Stored texel values: ``occupied [..., ]`` bool, ``features [..., 8]`` uint8 ->
    ``(feat0, feat1)`` ``[..., 4]`` uint8 with empties zeroed and ``feat0.R >= 1`` where occupied."""
    f = features.clone()
    f[~occupied] = 0
    r = f[..., 0]
    r[occupied] = r[occupied].clamp(min=1)
    f = f.numpy()
    return np.ascontiguousarray(f[..., :4]), np.ascontiguousarray(f[..., 4:])


def rgba_png(image: np.ndarray, level: int = 6) -> bytes:
    """``[H, W, 4]`` uint8 -> lossless RGBA PNG bytes (straight, not premultiplied, alpha)."""
    from PIL import Image

    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 4:
        raise ValueError(f"expected [H, W, 4] uint8, got {image.dtype} {image.shape}")
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buf, format="PNG", compress_level=level)
    return buf.getvalue()
