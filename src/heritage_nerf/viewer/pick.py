"""The viewer's pick in Python: the world point a click at a CSS pixel picks (docs/viewer.md,
"Picking"), for checks and measurements done in the viewer's maths without a browser.

web/src/pick.ts reads the G-buffer texel under the click; that texel holds the nearest fragment
whose feature texel is occupied, rasterised at the texel's centre. Here the same texel's centre
ray is cast against the asset's triangles with the reference renderer's rules (render/raster.cast,
the texel test of render/reference.py), so the point agrees with the browser's to float32
rounding. The section plane is not modelled (a pick with no section).
"""

from __future__ import annotations

import math

import numpy as np


def pick_ray(c2w, fov_y: float, css_size: tuple[float, float], x: float, y: float, supersample: int,
             pixel_ratio: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """``(eye [3], unit direction [3])`` of the G-buffer texel a click at CSS pixel ``(x, y)``
    reads, for a canvas of ``css_size = (w, h)`` CSS pixels.

    Args:
        c2w: 16 numbers column-major (``heritageViewer.getCamera().c2w``) or a ``[4, 4]`` matrix,
            camera-to-world in OpenGL axes.
        fov_y: vertical field of view, degrees.
        supersample: the manifest's ``supersample``.
        pixel_ratio: ``devicePixelRatio`` times the viewer's resolution scale.
    """
    m = np.asarray(c2w, np.float64)
    m = m.reshape(4, 4).T if m.size == 16 and m.ndim == 1 else m.reshape(4, 4)
    w, h = css_size
    gw, gh = math.floor(w * pixel_ratio) * supersample, math.floor(h * pixel_ratio) * supersample
    gx = min(gw - 1, math.floor(x / w * gw))
    gy = min(gh - 1, math.floor((1 - y / h) * gh))  # WebGL rows: 0 at the bottom
    nx, ny = 2 * (gx + 0.5) / gw - 1, 2 * (gy + 0.5) / gh - 1
    t = math.tan(math.radians(fov_y) / 2)
    d = m[:3, :3] @ np.array([nx * t * gw / gh, ny * t, -1.0])
    return m[:3, 3].copy(), d / np.linalg.norm(d)


def pick_point(asset, c2w, fov_y: float, css_size: tuple[float, float], x: float, y: float,
               pixel_ratio: float = 1.0) -> np.ndarray | None:
    """The world point the viewer picks at CSS pixel ``(x, y)``, or ``None`` over empty sky.

    Args:
        asset: :func:`heritage_nerf.render.load_asset` of the asset directory.
        c2w, fov_y, css_size, pixel_ratio: as :func:`pick_ray`.
    """
    import torch

    from heritage_nerf.render.raster import cast
    from heritage_nerf.render.reference import texel_index

    eye, d = pick_ray(c2w, fov_y, css_size, x, y, asset.supersample, pixel_ratio)
    m = np.asarray(c2w, np.float64)
    m = m.reshape(4, 4).T if m.size == 16 and m.ndim == 1 else m.reshape(4, 4)
    dev = asset.device
    o = torch.tensor(eye[None], dtype=torch.float32, device=dev)
    dirs = torch.tensor(d[None], dtype=torch.float32, device=dev)

    def occupied(tri, b1, b2):
        return asset.texels[texel_index(asset, tri, b1, b2), 0] > 0

    tri, t, _, _ = cast(asset.triangles, torch.tensor(m, dtype=torch.float32), o, dirs, (1, 1), occupied)
    if int(tri[0]) < 0:
        return None
    return eye + d * float(t[0])
