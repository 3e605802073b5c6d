"""Picking points on a baked asset as the viewer does: the surface under a pixel.

The viewer reads the G-buffer's nearest opaque fragment under the cursor and turns its depth
back into a world point on the pixel's ray. The reference renderer's ray caster finds the same
fragment exactly (the nearest triangle hit whose texel is occupied, render/raster), so
``pick_points`` is the viewer's maths with exact depth: the point is ``o + t d`` on the ray
through the pixel position given (``x + 0.5, y + 0.5`` is a pixel's centre).
"""

from __future__ import annotations

import torch

from heritage_nerf.functional.rays import camera_rays
from heritage_nerf.models.views import Camera
from heritage_nerf.render.asset import Asset
from heritage_nerf.render.raster import cast
from heritage_nerf.render.reference import texel_index


@torch.no_grad()
def pick_points(asset: Asset, camera: Camera, pixels) -> tuple[torch.Tensor, torch.Tensor]:
    """World points of the surface under pixel positions ``pixels [M, 2]`` (x right, y down,
    continuous: ``+0.5`` is a pixel's centre) of ``camera``.

    Returns ``(points [M, 3] float64, hit [M] bool)``; a pixel on empty sky (or on the sky's
    pages, docs/asset-format.md) gets ``hit`` False and NaN coordinates.
    """
    dev = asset.device
    uv = torch.as_tensor(pixels, dtype=torch.float32, device=dev).reshape(-1, 2)
    m = uv.shape[0]
    c2w = camera.c2w.to(dev).float()
    k = camera.intrinsics.to(dev).float()[None].expand(m, 4)
    dist = None if camera.distortion is None else camera.distortion.to(dev).float()[None].expand(m, 4)
    o, d = camera_rays(c2w[None].expand(m, 4, 4), k, uv, dist)

    # the sky's pages are drawn but are no surface to measure on (the viewer's pick leaves them out too)
    sky = torch.tensor([bool(p.get("sky")) for p in asset.manifest["pages"]] or [False], device=dev)

    def accept(tri, b1, b2):
        return (asset.texels[texel_index(asset, tri, b1, b2), 0] > 0) & ~sky[asset.page[tri]]

    tri, t, _, _ = cast(asset.triangles, c2w, o, d, (camera.width, camera.height), accept)
    hit = tri >= 0
    pts = o.double() + t.double()[:, None] * d.double()
    pts[~hit] = float("nan")
    return pts.cpu(), hit.cpu()
