"""Early ray termination: which depth-sorted hits of a ray can still change its image.

Alpha compositing ``C = Σ_i T_i α_i c_i + T_K · bg`` with ``T_i = Π_{j<i} (1 - α_j)``: once a
ray's transmittance is below ``stop_T``, everything behind contributes less than ``stop_T``
(colour, coverage, depth weight, and the gradients of all of them, which carry the same factor
``T_i``). The binary model (``α_b = 1[α > 0.5]``) sees nothing behind its first opaque hit, value
or straight-through gradient (every later ``T_b`` holds the factor ``1 - 1 = 0``).

A ray is therefore *settled* after hit ``i`` when

    not (need_continuous and T_{i+1} >= stop_T) and not (need_binary and fewer than n_opaque
    hits α_j > opaque, j <= i)

and only its hits up to and including that one are needed: a prefix of its row. ``n_opaque`` is 1
for the binary image itself; its straight-through gradient to the first opaque hit's opacity
also sees what lies behind it up to the next opaque hit (``∂T_b,i/∂α_b,o`` leaves out the factor
``1 - α_b,o = 0``), so training opacity needs 2. The compiled
tracer (csrc/trace.c, csrc/field.h) evaluates the opacity field at each hit as it walks and
stops there, which saves the walk behind a surface as well as all per-hit work after it;
:func:`keep_prefix` is the plain-torch rule on given opacities (the reference, and the path on
CUDA, where it trims the hits after a full trace).

Callers pick thresholds with a margin against float differences between the C and the torch
opacity (a few ulp): ``stop_T`` below the colour cut-off the renderer uses, ``opaque`` a little
above 0.5, so a hit the renderer needs is never dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class OpacityField:
    """The opacity branch of a feature mesh, as the tracer evaluates it.

    ``alpha(x) = sigmoid(w2 · relu(w1 · h(x) + b1) + b2)`` with ``h`` the trilinear corner
    features of ``table`` (functional/hashgrid).
    """

    table: torch.Tensor
    """``[T, F]`` corner features the opacity branch reads (the frozen copy once frozen)."""
    w1: torch.Tensor
    """``[H, F]`` first layer weight."""
    b1: torch.Tensor
    """``[H]`` first layer bias."""
    w2: torch.Tensor
    """``[1, H]`` output layer weight."""
    b2: torch.Tensor
    """``[1]`` output layer bias."""
    patch: int = 0
    """0: opacity at the hit point; ``P > 1``: at the nearest texel centre of the hit quad's
    ``P x P`` patch (quantisation-aware rendering, FeatureMesh._texel_points)."""


@dataclass
class StopRule:
    """When a ray is settled (module docstring)."""

    field: OpacityField
    stop_T: float = 0.0
    """Continuous model: needed while transmittance >= this (0 = the continuous model is not
    rendered)."""
    opaque: float = 1.0
    """Binary model: needed until ``n_opaque`` hits' opacity exceeds this (>= 1 = not rendered)."""
    n_opaque: int = 1
    """Opaque hits the binary model needs: 1 for its image, 2 for the opacities' gradients."""
    min_alpha: float = 0.0
    """Hits with opacity below this are dropped wherever they are (0: none): they weigh at most
    that much in the image, and every gradient through them carries the factor
    ``α (1 - α)`` of the sigmoid (or their weight), so they teach almost nothing either."""


CURVED_MIN_ALPHA = 0.01
"""In curved cells (where the renderer takes hits on the world triangles, FeatureMesh), hits are
dropped only below this, whatever ``min_alpha``: the opacity judged at the grid hit can be a
neighbouring texel's."""


def keep_prefix(alpha: torch.Tensor, valid: torch.Tensor, stop_T: float, opaque: float,
                n_opaque: int = 1, min_alpha: float = 0.0, curved: torch.Tensor | None = None) -> torch.Tensor:
    """The hits a ray needs, by the rule of the module docstring.

    Args:
        alpha: ``[R, K]`` opacity of each ray's depth-sorted hits (anything at padding).
        valid: ``[R, K]`` bool, real hits (a prefix of each row).
        stop_T, opaque, n_opaque, min_alpha: as in :class:`StopRule`.
        curved: optional ``[R, K]`` bool, hits in curved cells: dropped only below
            :data:`CURVED_MIN_ALPHA`, and an opaque one counts half towards ``n_opaque`` (the
            binary image then keeps the next opaque hit too, in case the world triangle shows
            this one clear).
    Returns: ``[R, K]`` bool, ``valid`` cut after each ray's settling hit, without the hits
        clearer than ``min_alpha`` (which count for nothing in the rule either).
    """
    lo = torch.full_like(alpha, min_alpha)
    if curved is not None:
        lo = torch.where(curved, torch.full_like(alpha, min(min_alpha, CURVED_MIN_ALPHA)), lo)
    clear = valid & (alpha < lo)
    valid = valid & ~clear
    a = torch.where(valid, alpha, torch.zeros((), dtype=alpha.dtype, device=alpha.device))
    T_after = torch.cumprod(1 - a, dim=1)
    halves = (a > opaque).to(torch.int32) * (2 if curved is None else torch.where(curved, 1, 2))
    seen = torch.cumsum(halves, dim=1) >= 2 * n_opaque
    settled = torch.ones_like(valid)
    if stop_T > 0:
        settled &= T_after < stop_T
    if opaque < 1:
        settled &= seen
    settled &= valid
    # hits after the first settling one are dropped: exclusive running "any"
    before = torch.cumsum(settled.to(torch.int32), dim=1) - settled.to(torch.int32)
    return valid & (before == 0)


@torch.no_grad()
def field_alpha(field: OpacityField, qt: torch.Tensor, cell: torch.Tensor, seg: torch.Tensor, og: torch.Tensor,
                dg: torch.Tensor, offsets: torch.Tensor, res: int) -> torch.Tensor:
    """Plain-torch opacity of found hits ``[M]`` (codes ``qt``, cells ``cell``, segment indices
    ``seg`` into the grid rays ``og, dg [S, 3]``), as csrc/trace.c evaluates it."""
    from heritage_nerf.functional import hashgrid, quads

    _, b1, b2, frac = quads.hit_geometry(qt, cell, seg, og, dg, offsets, res)
    if field.patch > 1:
        cijk, frac = quads.texel_point(qt, b1, b2, offsets, res, field.patch)
    else:
        cijk = quads.unflatten_index(cell, res)
    h = hashgrid.interpolate(field.table.detach(), cijk, frac, res)
    hidden = torch.relu(h @ field.w1.detach().T + field.b1.detach())
    return torch.sigmoid(hidden @ field.w2.detach().T + field.b2.detach())[:, 0]


def trim_rows(alpha: torch.Tensor, valid: torch.Tensor, seg_ray: torch.Tensor | None, stop_T: float,
              opaque: float, n_opaque: int = 1, min_alpha: float = 0.0,
              curved: torch.Tensor | None = None) -> torch.Tensor:
    """:func:`keep_prefix` on traced rows: ``alpha, valid [S, K]`` per segment, ``seg_ray [S]`` the
    ray of each segment (consecutive segments of a ray in depth order; None: one ray each),
    ``curved [S, K]`` hits in curved cells (or None).
    Returns ``[S, K]`` bool, the hits each segment keeps."""
    if seg_ray is None:
        return keep_prefix(alpha, valid, stop_T, opaque, n_opaque, min_alpha, curved)
    S, K = valid.shape
    lin = valid.reshape(-1).nonzero()[:, 0]
    ray = seg_ray.index_select(0, lin // max(K, 1))
    R = int(seg_ray.max()) + 1 if S else 0
    counts = torch.bincount(ray, minlength=R)
    Kr = int(counts.max()) if lin.numel() else 0
    pos = torch.arange(lin.shape[0], device=lin.device) - (torch.cumsum(counts, 0) - counts).index_select(0, ray)
    dst = ray * Kr + pos
    a = alpha.new_zeros(R * Kr).index_copy_(0, dst, alpha.reshape(-1).index_select(0, lin)).reshape(R, Kr)
    v = torch.zeros(R * Kr, dtype=torch.bool, device=valid.device).index_fill_(0, dst, True).reshape(R, Kr)
    c = None
    if curved is not None:
        c = torch.zeros(R * Kr, dtype=torch.bool, device=valid.device).index_copy_(
            0, dst, curved.reshape(-1).index_select(0, lin)).reshape(R, Kr)
    keep = keep_prefix(a, v, stop_T, opaque, n_opaque, min_alpha, c).reshape(-1).index_select(0, dst)
    seg_keep = torch.zeros(S * K, dtype=torch.bool, device=valid.device).index_copy_(0, lin, keep)
    return seg_keep.reshape(S, K)
