"""The reference renderer of a baked asset: the viewer's math, in torch, on CPU or CUDA.

Per sub-sample ray (``s x s`` per pixel, sub-pixel centres as in functional/rays):

1. the nearest triangle hit whose texel is occupied (render/raster: depth test + discard);
   the texel is the NEAREST sample at the hit's interpolated UV,
   ``(floor(u W), floor((1 - v) H))`` of the triangle's page, occupied when ``feat0.R > 0``;
2. its 8 features ``f = [feat0.rgba, feat1.rgba] / 255``: that texel's (``nearest``), or with
   the manifest's ``bilinear`` filter (docs/asset-format.md, "Texel filter") the blend of the
   four texel centres around the UV inside the nearest texel's patch, over the occupied ones.

Per pixel (exactly ``FeatureMesh._pixel_shade``): with ``n`` covered sub-samples,
``f_avg = mean of their f``, ``d = normalise(sum of their unit ray directions)``,
``rgb = (n / s^2) * sigmoid(MLP([f_avg, d])) + (1 - n / s^2) * background``.
"""

from __future__ import annotations

import torch

from heritage_nerf.models.views import Camera, camera_ray_batch
from heritage_nerf.render.asset import Asset
from heritage_nerf.render.raster import cast


def _hit_uv(asset: Asset, tri: torch.Tensor, b1: torch.Tensor, b2: torch.Tensor):
    """Page texel-space coordinates ``(X, Y)`` ``[M]`` (``u W``, ``(1 - v) H``) of hits, their
    page's ``W, H`` and first row."""
    uv = asset.uvs[tri]  # [M, 3, 2]
    w = torch.stack([1 - b1 - b2, b1, b2], -1)
    u, v = (w[..., None] * uv).sum(1).unbind(-1)
    pg = asset.page[tri]
    W, H = asset.page_size[pg, 0], asset.page_size[pg, 1]
    return u * W, (1 - v) * H, W, H, asset.page_start[pg]


def _nearest(X, Y, W, H):
    """Column and row ``[M]`` of the texel holding texel-space points ``(X, Y)``."""
    x = torch.minimum(torch.floor(X).long().clamp(min=0), W - 1)
    return x, torch.minimum(torch.floor(Y).long().clamp(min=0), H - 1)


def texel_index(asset: Asset, tri: torch.Tensor, b1: torch.Tensor, b2: torch.Tensor) -> torch.Tensor:
    """``[M]`` row of ``asset.texels`` of the nearest texel of hits at barycentrics ``(b1, b2)`` of
    triangles ``tri`` (the texel that decides whether the hit is kept)."""
    X, Y, W, H, start = _hit_uv(asset, tri, b1, b2)
    x, y = _nearest(X, Y, W, H)
    return start + y * W + x


def texel_features(asset: Asset, tri: torch.Tensor, b1: torch.Tensor, b2: torch.Tensor,
                   texel_filter: str | None = None) -> torch.Tensor:
    """``[M, 8]`` features in [0, 1] that hits at barycentrics ``(b1, b2)`` of triangles ``tri`` read.

    ``texel_filter``: the manifest's (default) or ``nearest`` / ``bilinear`` to read it
    otherwise. Bilinear: the texel-centre lattice ``(X - 0.5, Y - 0.5)``, inside the patch of
    the nearest texel (``P`` texels a side, its centres ``0 .. P - 1``), four texels
    ``k0 = min(floor(x), P - 2)``, ``k0 + 1`` per axis, weights bilinear times occupied,
    renormalised (the nearest texel alone where none is occupied)."""
    filt = texel_filter or asset.texel_filter
    if filt not in ("nearest", "bilinear"):
        raise ValueError(f"unknown texel filter {filt!r} (nearest, bilinear)")
    X, Y, W, H, start = _hit_uv(asset, tri, b1, b2)
    xn, yn = _nearest(X, Y, W, H)
    near = start + yn * W + xn
    if filt == "nearest":
        return asset.texels[near].float() / 255.0
    P = asset.patch
    x0, y0 = (xn // P) * P, (yn // P) * P  # the nearest texel's patch
    lx = (X - 0.5 - x0).clamp(0, P - 1)
    ly = (Y - 0.5 - y0).clamp(0, P - 1)
    kx, ky = lx.floor().clamp(max=P - 2), ly.floor().clamp(max=P - 2)
    wx, wy = lx - kx, ly - ky
    kx, ky = x0 + kx.long(), y0 + ky.long()
    rows = torch.stack([start + ky * W + kx, start + ky * W + kx + 1,
                        start + (ky + 1) * W + kx, start + (ky + 1) * W + kx + 1], 1)  # [M, 4]
    w = torch.stack([(1 - wx) * (1 - wy), wx * (1 - wy), (1 - wx) * wy, wx * wy], 1)
    t = asset.texels[rows.reshape(-1)].reshape(-1, 4, 8).float() / 255.0
    wo = w * (t[:, :, 0] > 0)
    s = wo.sum(1, keepdim=True)
    f = (wo[:, :, None] * t).sum(1) / s.clamp(min=1e-12)
    none = s[:, 0] <= 0
    if bool(none.any()):
        f[none] = asset.texels[near[none]].float() / 255.0
    return f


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
                 background: torch.Tensor | None = None, max_pairs: int = 1 << 21, quads: bool = False,
                 texel_filter: str | None = None) -> dict:
    """Render ``asset`` from ``camera`` on the asset's device.

    Args:
        asset: from :func:`heritage_nerf.render.load_asset` (``.to(device)`` to choose the device).
        camera: pinhole camera (OpenGL axes; distortion, if any, is applied to the rays).
        supersample: sub-samples per pixel side (default: the asset's, i.e. the viewer's).
        background: ``[3]`` colour behind the asset (default: the manifest's).
        max_pairs: ray-triangle tests held in memory at once.
        texel_filter: read the texels with this filter, not the manifest's (``nearest``: what
            an exporter whose viewer reads one texel shows).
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
        feats[idx] = texel_features(asset, tri[idx], b1[idx], b2[idx], texel_filter)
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
