"""The reference renderer of a baked asset: the viewer's math, in torch, on CPU or CUDA.

Per sub-sample ray (``s x s`` per pixel, sub-pixel centres as in functional/rays):

1. the nearest triangle hit whose texel is occupied (render/raster: depth test + discard);
   the texel is the NEAREST sample at the hit's interpolated UV,
   ``(floor(u W), floor((1 - v) H))`` of the triangle's page, occupied when ``feat0.R > 0``;
2. its 8 features ``f = [feat0.rgba, feat1.rgba] / 255``.

Per pixel (exactly ``FeatureMesh._pixel_shade``): with ``n`` covered sub-samples,
``f_avg = mean of their f``, ``d = normalise(sum of their unit ray directions)``,
``rgb = (n / s^2) * sigmoid(MLP([f_avg, d])) + (1 - n / s^2) * background``.
"""

from __future__ import annotations

import torch

from heritage_nerf.models.views import Camera, camera_ray_batch
from heritage_nerf.render.asset import Asset
from heritage_nerf.render.raster import cast


def texel_index(asset: Asset, tri: torch.Tensor, b1: torch.Tensor, b2: torch.Tensor) -> torch.Tensor:
    """``[M]`` row of ``asset.texels`` read by hits at barycentrics ``(b1, b2)`` of triangles ``tri``."""
    uv = asset.uvs[tri]  # [M, 3, 2]
    w = torch.stack([1 - b1 - b2, b1, b2], -1)
    u, v = (w[..., None] * uv).sum(1).unbind(-1)
    pg = asset.page[tri]
    W, H = asset.page_size[pg, 0], asset.page_size[pg, 1]
    x = torch.minimum(torch.floor(u * W).long().clamp(min=0), W - 1)
    y = torch.minimum(torch.floor((1 - v) * H).long().clamp(min=0), H - 1)
    return asset.page_start[pg] + y * W + x


def colour_mlp(layers: list, x: torch.Tensor) -> torch.Tensor:
    """``sigmoid(MLP(x))`` with ReLU between layers: ``x [M, in] -> [M, 3]``."""
    for i, (w, b) in enumerate(layers):
        x = x @ w + b
        if i + 1 < len(layers):
            x = torch.relu(x)
    return torch.sigmoid(x)


def shade(layers, feats: torch.Tensor, covered: torch.Tensor, dirs: torch.Tensor, ss: int,
          background: torch.Tensor | None):
    """Viewer shading of ``P`` pixels from their sub-samples.

    Args: ``feats [P*ss, 8]`` in [0, 1], ``covered [P*ss]`` bool, ``dirs [P*ss, 3]`` unit,
        ``ss`` sub-samples per pixel (consecutive), ``background [3]`` or None (black).
    Returns: ``(rgb [P, 3], coverage [P])``.
    """
    cov_r = covered.to(feats.dtype)
    n = cov_r.reshape(-1, ss).sum(1)
    f_sum = (cov_r[:, None] * feats).reshape(-1, ss, feats.shape[1]).sum(1)
    d_sum = (cov_r[:, None] * dirs).reshape(-1, ss, 3).sum(1)
    hit = n > 0.5
    rgb = torch.zeros(n.shape[0], 3, device=feats.device, dtype=feats.dtype)
    if bool(hit.any()):
        f_avg = f_sum[hit] / n[hit, None]
        d_avg = d_sum[hit] / d_sum[hit].norm(dim=-1, keepdim=True).clamp(min=1e-12)
        rgb[hit] = colour_mlp(layers, torch.cat([f_avg, d_avg], -1))
    cov = n / ss
    rgb = cov[:, None] * rgb
    if background is not None:
        rgb = rgb + (1 - cov)[:, None] * background.to(rgb)
    return rgb, cov


@torch.no_grad()
def render_asset(asset: Asset, camera: Camera, supersample: int | None = None,
                 background: torch.Tensor | None = None, max_pairs: int = 1 << 21, quads: bool = False) -> dict:
    """Render ``asset`` from ``camera`` on the asset's device.

    Args:
        asset: from :func:`heritage_nerf.render.load_asset` (``.to(device)`` to choose the device).
        camera: pinhole camera (OpenGL axes; distortion, if any, is applied to the rays).
        supersample: sub-samples per pixel side (default: the asset's, i.e. the viewer's).
        background: ``[3]`` colour behind the asset (default: the manifest's).
        max_pairs: ray-triangle tests held in memory at once.
        quads: also return ``"quad" [H, W, s*s]`` int64, the quad (index in page order, as the
            manifest's pages list them) each sub-sample shows, -1 where none.
    Returns: ``{"rgb" [H, W, 3], "acc" [H, W] coverage, "depth" [H, W] mean distance of the
        covered sub-samples (0 where none)}``, float32 on the CPU.
    """
    dev = asset.device
    s = int(supersample or asset.supersample)
    ss = s * s
    o, d = camera_ray_batch(camera, dev, s)

    def accept(tri, b1, b2):
        return asset.texels[texel_index(asset, tri, b1, b2), 0] > 0

    tri, t, b1, b2 = cast(asset.triangles, camera.c2w, o, d, (camera.width, camera.height), accept,
                          max_pairs=max_pairs)
    covered = tri >= 0
    feats = torch.zeros(o.shape[0], 8, device=dev)
    idx = covered.nonzero()[:, 0]
    if idx.numel():
        feats[idx] = asset.texels[texel_index(asset, tri[idx], b1[idx], b2[idx])].float() / 255.0
    bg = asset.background if background is None else torch.as_tensor(background, dtype=torch.float32)
    rgb, cov = shade(asset.layers, feats, covered, d, ss, bg.to(dev))
    tz = torch.where(covered, t, torch.zeros_like(t)).reshape(-1, ss).sum(1)
    depth = tz / covered.reshape(-1, ss).sum(1).clamp(min=1)
    h, w = camera.height, camera.width
    out = {"rgb": rgb.reshape(h, w, 3).float().cpu(), "acc": cov.reshape(h, w).float().cpu(),
           "depth": depth.reshape(h, w).float().cpu()}
    if quads:
        out["quad"] = torch.where(covered, tri // 2, torch.full_like(tri, -1)).reshape(h, w, ss).cpu()
    return out
