"""The evidence map: one RGBA texel per baked quad saying how well the training photos saw it.

For each atlas page, ``shape{i}.evidence.png`` is ``cols x rows`` texels (the page's feature
textures divided by the patch size ``P``); texel ``(j mod cols, floor(j / cols))``, row 0 at the
top, belongs to the page's patch ``j``. Sampled NEAREST at a fragment's own UV (flipY as the
feature textures), it gives the fragment's quad (``floor(u W / P) = j mod cols`` since
``W = cols P``). Channels:

- R: training photos that show the quad as the first opaque surface of one of their traced rays
  (bake/visibility.evidence), 255 meaning 255 or more;
- G, B: the best sampling over those photos, pixels (at the training downscale) per scene unit,
  times :data:`PPU_SCALE`, as a 16-bit number with G the high byte (capped at 65535);
- A: 255 on a used slot, 0 on the unused tail of the last row.

The manifest's ``"evidence"`` key (:func:`manifest_entry`) names the files and these rules.
"""

from __future__ import annotations

import numpy as np

from heritage_nerf.bake import atlas
from heritage_nerf.files import png_bytes

PPU_SCALE = 4.0
"""G,B hold ``round(px_per_unit * PPU_SCALE)``: a quarter-pixel step, up to 16383 px per unit."""


def page_name(i: int) -> str:
    return f"shape{i}.evidence.png"


def evidence_pixels(pg: atlas.Page, seen_by: np.ndarray, px_per_unit: np.ndarray) -> np.ndarray:
    """``[rows, cols, 4]`` uint8 evidence texels of page ``pg`` from the kept quads' arrays
    ``seen_by [Q]`` and ``px_per_unit [Q]`` (all pages' quads, in kept order)."""
    sl = slice(pg.first, pg.first + pg.count)
    n = np.clip(np.asarray(seen_by[sl]), 0, 255).astype(np.uint8)
    q = np.clip(np.round(np.asarray(px_per_unit[sl], np.float64) * PPU_SCALE), 0, 65535).astype(np.uint32)
    px = np.zeros((pg.rows * pg.cols, 4), np.uint8)
    px[:pg.count, 0] = n
    px[:pg.count, 1] = q >> 8
    px[:pg.count, 2] = q & 255
    px[:pg.count, 3] = 255
    return px.reshape(pg.rows, pg.cols, 4)


def encode(pages: list[atlas.Page], seen_by, px_per_unit) -> dict[str, bytes]:
    """``{file name: PNG bytes}`` of every page's evidence texture."""
    return {page_name(pg.index): png_bytes(evidence_pixels(pg, seen_by, px_per_unit)) for pg in pages}


def decode(rgba: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``[rows, cols, 4]`` uint8 -> ``(seen_by, px_per_unit, used)`` per texel (the reader's side)."""
    rgba = np.asarray(rgba)
    ppu = (rgba[..., 1].astype(np.float64) * 256 + rgba[..., 2]) / PPU_SCALE
    return rgba[..., 0].astype(np.int32), ppu, rgba[..., 3] > 0


def manifest_entry(pages: list[atlas.Page], train_views: int, downscale) -> dict:
    """The manifest's ``"evidence"`` object (docs/asset-format.md, "Evidence map")."""
    return {
        "pages": [page_name(pg.index) for pg in pages],
        "layout": "one texel per patch: texel (j mod cols, floor(j / cols)) of a page, row 0 at the "
                  "top, is its patch j; sample NEAREST at the fragment's UV",
        "views_channel": "r",
        "px_per_unit": f"(g*256+b)/{PPU_SCALE:g}",
        "used": "a > 0",
        "train_views": int(train_views),
        "downscale": downscale,
        "rule": "views: training photos showing the quad as the first opaque surface of a traced ray; "
                "px_per_unit: their best sampling of it, pixels at the training downscale per scene unit",
    }
