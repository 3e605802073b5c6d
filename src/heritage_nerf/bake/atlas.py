"""Atlas layout: where each kept quad's ``P x P`` texel patch lives, and the UVs that reach it.

Quads are laid out in order, row-major, ``cols`` patches per row, on pages of at most
``page x page`` texels; a page that is full starts the next (``shape0``, ``shape1``, ...). A page
is ``cols * P`` texels wide and ``rows * P`` high (``rows`` as many as its quads need), so small
assets get small textures. Texel ``(k, l)`` of the patch at ``(x0, y0)`` is image pixel
``(column x0 + k, row y0 + l)``, rows counted from the top of the PNG.

UVs (OBJ / WebGL convention, ``v`` up): quad corner ``(s, t)`` in ``{0, 1}^2`` gets

    u = (x0 + 0.5 + s (P-1)) / W,     v = 1 - (y0 + 0.5 + t (P-1)) / H

so that texel centres are at ``s = k / (P-1)``: with NEAREST sampling, the fragment at ``(s, t)``
(UVs interpolate linearly on each triangle, as ``(s, t)`` do) reads column
``floor(u W) = x0 + round(s (P-1))`` and row ``floor((1 - v) H) = y0 + round(t (P-1))`` -- the
model's nearest texel. A patch never bleeds: ``s in [0, 1]`` stays inside its ``P`` texels (the
half texel beyond each edge is the published "1 px padding" of 16 + 1 texels).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# corners V00, V10, V11, V01 in quad coordinates (s, t), the order of functional/quads
CORNER_ST = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


@dataclass
class Page:
    """One atlas page."""

    index: int
    first: int
    """Index (in the kept order) of the page's first quad."""
    count: int
    cols: int
    rows: int
    patch: int

    @property
    def width(self) -> int:
        return self.cols * self.patch

    @property
    def height(self) -> int:
        return self.rows * self.patch


def plan_pages(n_quads: int, patch: int, page: int = 4096) -> list[Page]:
    """Split ``n_quads`` patches into pages of at most ``page x page`` texels.

    Full pages are ``page // P`` patches square; the last one is as small as it can be while
    staying near square (``cols = ceil(sqrt(count))``).
    """
    if patch < 2:
        raise ValueError(f"patch must be at least 2 texels, got {patch}")
    side = page // patch
    if side < 1:
        raise ValueError(f"page size {page} is smaller than one {patch}x{patch} patch")
    per_page = side * side
    pages, first = [], 0
    while first < n_quads:
        count = min(per_page, n_quads - first)
        cols = min(side, math.ceil(math.sqrt(count)))
        rows = math.ceil(count / cols)
        pages.append(Page(len(pages), first, count, cols, rows, patch))
        first += count
    return pages


def plan_groups(counts: list[int], patch: int, page: int = 4096) -> list[Page]:
    """:func:`plan_pages` for consecutive groups of quads (``counts [n0, n1, ...]``, in kept
    order), each group starting a page of its own (the sky's quads, which a viewer may hide,
    never share a page with the mesh's). Page indices and ``first`` run on across the groups."""
    pages, first = [], 0
    for n in counts:
        for pg in plan_pages(n, patch, page):
            pages.append(Page(len(pages), first + pg.first, pg.count, pg.cols, pg.rows, patch))
        first += n
    return pages


def patch_origins(pg: Page) -> np.ndarray:
    """``[count, 2]`` int ``(x0, y0)`` texel origin of each of the page's patches."""
    j = np.arange(pg.count)
    return np.stack([(j % pg.cols) * pg.patch, (j // pg.cols) * pg.patch], axis=1)


def corner_uvs(pg: Page) -> np.ndarray:
    """``[count, 4, 2]`` float64 UVs of the corners V00, V10, V11, V01 of the page's quads."""
    o = patch_origins(pg).astype(np.float64)[:, None, :]  # [count, 1, 2]
    xy = o + 0.5 + CORNER_ST[None] * (pg.patch - 1)  # [count, 4, 2] texel-space (x right, y down)
    u = xy[..., 0] / pg.width
    v = 1.0 - xy[..., 1] / pg.height
    return np.stack([u, v], axis=-1)


def page_image(pg: Page, patches: np.ndarray) -> np.ndarray:
    """Assemble ``patches [count, P, P, C]`` (indexed ``[q, row l, column k]``) into the page's
    ``[H, W, C]`` image; unused slots stay zero (empty)."""
    P, C = pg.patch, patches.shape[-1]
    img = np.zeros((pg.rows * pg.cols, P, P, C), dtype=patches.dtype)
    img[:pg.count] = patches
    img = img.reshape(pg.rows, pg.cols, P, P, C).transpose(0, 2, 1, 3, 4)
    return np.ascontiguousarray(img.reshape(pg.height, pg.width, C))
