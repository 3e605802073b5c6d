"""Rendering without gradients that stops each ray early (evaluation, previews, videos).

:meth:`FeatureMesh.render` evaluates features and opacity at every hit a ray has before it
composites. Without gradients most of that is wasted in real scenes: a ray through a contracted
grid crosses ~120 quads, but its colour is settled after the first few (continuous: once
transmittance is below ``stop_T``; binary: at the first opaque hit). Here the depth-sorted hits
are taken in growing windows (8, 16, 32, ... columns) and only for rays still open.

Same results as ``render`` under ``torch.no_grad()`` up to ``stop_T`` (the colour and depth left
behind a closed ray are at most ``stop_T`` times the background and the farthest hit);
tests/models/test_windowed.py checks the agreement.
"""

from __future__ import annotations

import torch

from heritage_nerf.functional import native


@torch.no_grad()
def render_windowed(model, origins: torch.Tensor, dirs: torch.Tensor, background, *, continuous: bool,
                    binary: bool, supersample: int = 1, quantize: bool = False, near: float = 0.0,
                    colour_eps: float = 1e-4, stop_T: float | None = None, window: int = 8,
                    terminate: bool = False, min_alpha: float = 0.0) -> dict:
    """The outputs of ``model.render`` (same arguments, one of ``continuous`` / ``binary``).
    ``terminate``: the trace itself already stops rays at ``stop_T`` / their first opaque hit
    (FeatureMesh.stop_rule), so the hits behind are never searched. ``stop_T`` defaults to a
    tenth of ``colour_eps``; ``min_alpha``: the continuous model's hits clearer than this are
    dropped (as training saw them with ``TrainConfig.min_hit_alpha``)."""
    if stop_T is None:
        stop_T = 0.1 * colour_eps
    if continuous and binary:
        raise ValueError("render the continuous and the binary model separately")
    dev, R = origins.device, origins.shape[0]
    snap = model.opacity_frozen and continuous
    occ = model.occupancy
    if binary and model.occupancy_binary.numel():
        occ = model.occupancy_binary
    # Only where the compiled tracer stops the walk: elsewhere (CUDA) the rule would trim a full
    # trace after evaluating every hit once more, work the windows below already avoid.
    native_trace = origins.device.type == "cpu" and native.available()
    # The binary image needs only each ray's first hit above 0.5: the tracer reports no clearer
    # hit (a margin below 0.5 for float differences between its opacity and torch's). A foggy
    # model in training (held-out checks, previews) would otherwise have every ray walk and
    # shade the whole grid, looking for an opaque hit it may never find.
    min_alpha = 0.5 - 1e-3 if binary else min_alpha
    rule = model.stop_rule(continuous, binary, quantize, stop_T, min_alpha) if terminate and native_trace else None
    h = model.trace_rays(origins, dirs, occ, near, rule, binary=binary)
    K = h.K
    if rule is not None:  # the trace has already cut every ray where it settles: one window
        window = max(window, K)
    valid = torch.zeros(R * K, dtype=torch.bool, device=dev).index_fill_(0, h.lin, True).reshape(R, K)
    idx = torch.zeros(R * K, dtype=torch.long, device=dev).index_copy_(
        0, h.lin, torch.arange(h.lin.shape[0], device=dev)).reshape(R, K)
    open_ = torch.ones(R, dtype=torch.bool, device=dev)
    T = torch.ones(R, device=dev)
    rgb = torch.zeros(R, 3, device=dev)
    depth = torch.zeros(R, device=dev)
    first_f = torch.zeros(R, 8, device=dev)
    first_t = torch.zeros(R, device=dev)
    found = torch.zeros(R, dtype=torch.bool, device=dev)
    colour_mlp = model.snap_colour_mlp if snap else model.colour_mlp
    evaluated = 0
    k0 = 0
    while k0 < K and bool(open_.any()):
        k1 = min(K, k0 + window)
        rk = (valid[:, k0:k1] & open_[:, None]).nonzero()
        if rk.numel():
            ri, col = rk[:, 0], rk[:, 1]
            j = idx[ri, col + k0]
            qt_h, cell_h, seg_h = h.qt[j], h.cell[j], h.seg[j]
            t_h, feat, alpha, pos, tex = model.hit_fields(qt_h, cell_h, seg_h, h.segments, origins, dirs, quantize,
                                                          snap, world=binary)
            evaluated += int(j.shape[0])
            W = k1 - k0
            if continuous:
                a = torch.zeros(R, W, device=dev).index_put_((ri, col), alpha)
                keep = 1 - a
                excl = torch.cumprod(torch.cat([torch.ones(R, 1, device=dev), keep[:, :-1]], 1), 1)
                T_h = (T[:, None] * excl)[ri, col]
                w_h = T_h * alpha
                shade = (T_h > colour_eps).nonzero()[:, 0]
                f = model.hit_texture(feat, pos, tex, quantize, snap, idx=shade)
                c = colour_mlp.rgb(f, dirs[ri[shade]])
                rgb.index_add_(0, ri[shade], w_h[shade, None] * c)
                depth.index_add_(0, ri, w_h * t_h)
                T = T * keep.prod(1)
                open_ &= T >= stop_T
            else:
                opaque = alpha > 0.5
                best = torch.full((R,), W, dtype=torch.long, device=dev)
                best = best.scatter_reduce(0, ri[opaque], col[opaque], reduce="amin")
                win = (opaque & (col == best[ri])).nonzero()[:, 0]
                r_w = ri[win]
                first_f[r_w] = model.hit_texture(feat, pos, tex, quantize, idx=win)
                first_t[r_w] = t_h[win]
                found[r_w] = True
                open_ &= ~found
        k0, window = k1, 2 * window
    out = {"hits": evaluated, "overflow": h.overflow}
    if continuous:
        bg = model.ray_background(origins, dirs, background, supersample, quantize, snap)[1]
        out["rgb"] = rgb if bg is None else rgb + T[:, None] * bg
        out["depth"] = depth
        out["acc"] = 1 - T
        return out
    wb = found.float()[:, None]
    sky_f, bg = model.ray_background(origins, dirs, background, supersample, quantize)
    if supersample > 1 or model.opacity_frozen:
        out.update(model._pixel_shade(wb[:, 0], first_t * wb[:, 0], wb[:, 0], first_f, torch.arange(R, device=dev),
                                      dirs, supersample, background, sky_f))
        return out
    c = torch.zeros(R, 3, device=dev)
    hit = found.nonzero()[:, 0]
    c[hit] = model.colour_mlp.rgb(first_f[hit], dirs[hit])
    out["rgb_binary"] = c if bg is None else c + (1 - wb) * bg
    out["depth_binary"] = first_t * wb[:, 0]
    out["acc_binary"] = wb[:, 0]
    return out
