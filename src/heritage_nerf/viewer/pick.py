"""The viewer's click, in Python: which world point a click at a CSS pixel of the canvas picks
(docs/viewer.md, "Picking"), for checks and measurements in the viewer's maths without a browser.

web/src/pick.ts reads the G-buffer texel under the click; that texel holds the nearest fragment
whose feature texel is occupied, rasterised at the texel's centre. This module finds that texel
and its centre (:func:`gbuffer_texel`), and casts the centre's ray on the asset with
:func:`heritage_nerf.measure.pick.pick_points` (the reference renderer's rules), so the point
agrees with the browser's to the rasteriser's interpolation (tests/web/test_viewer_measure.py:
1e-4 units). The section plane is not modelled (a pick with no section).
"""

from __future__ import annotations

import math

import numpy as np


def _c2w(c2w) -> np.ndarray:
    m = np.asarray(c2w, np.float64)
    return m.reshape(4, 4).T if m.ndim == 1 else m.reshape(4, 4)  # 16 numbers are column-major


def gbuffer_texel(css_size: tuple[float, float], x: float, y: float, supersample: int,
                  pixel_ratio: float = 1.0) -> tuple[int, int, int, int]:
    """``(gx, gy, GW, GH)``: the G-buffer texel (WebGL rows: 0 at the bottom) a click at CSS pixel
    ``(x, y)`` of a ``css_size = (w, h)`` canvas reads, and the G-buffer's size.

    Args:
        supersample: the manifest's ``supersample``.
        pixel_ratio: ``devicePixelRatio`` times the viewer's resolution scale.
    """
    w, h = css_size
    gw, gh = math.floor(w * pixel_ratio) * supersample, math.floor(h * pixel_ratio) * supersample
    return min(gw - 1, math.floor(x / w * gw)), min(gh - 1, math.floor((1 - y / h) * gh)), gw, gh


def pick_point(asset, c2w, fov_y: float, css_size: tuple[float, float], x: float, y: float,
               pixel_ratio: float = 1.0) -> np.ndarray | None:
    """The world point the viewer picks at CSS pixel ``(x, y)``, or ``None`` over empty sky.

    Args:
        asset: :func:`heritage_nerf.render.load_asset` of the asset directory.
        c2w: 16 numbers column-major (``heritageViewer.getCamera().c2w``) or a ``[4, 4]`` matrix,
            camera-to-world in OpenGL axes.
        fov_y: vertical field of view, degrees (``getCamera().fovY``).
        css_size, pixel_ratio: the canvas, as :func:`gbuffer_texel`.
    """
    import torch

    from heritage_nerf.measure.pick import pick_points
    from heritage_nerf.models.views import Camera

    gx, gy, gw, gh = gbuffer_texel(css_size, x, y, asset.supersample, pixel_ratio)
    f = gh / (2 * math.tan(math.radians(fov_y) / 2))  # the G-buffer as an image: square pixels
    cam = Camera(torch.tensor(_c2w(c2w), dtype=torch.float32), torch.tensor([f, f, gw / 2, gh / 2]), gw, gh)
    # the texel's centre as a continuous image position (x right, y down)
    pts, hit = pick_points(asset, cam, [[gx + 0.5, gh - 1 - gy + 0.5]])
    return pts[0].numpy() if bool(hit[0]) else None
