"""Alpha compositing of depth-sorted hits and the straight-through binarisation.

Hits are laid out as ``[R, K]`` rows (ray r's hits in depth order, padded; ``valid`` marks real
entries). This is alpha compositing of surfaces, not density integration:
``C = Σ_i T_i α_i c_i + T_K · background`` with ``T_i = Π_{j<i} (1 - α_j)``.
"""

from __future__ import annotations

import torch

from heritage_nerf.functional import native


def binarize(alpha: torch.Tensor) -> torch.Tensor:
    """Straight-through estimator: forward ``1[α > 0.5]``, backward the identity (dα_b/dα = 1)."""
    hard = (alpha > 0.5).to(alpha.dtype)
    return alpha + (hard - alpha).detach()


class _ScaleGradient(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, scale):
        ctx.save_for_backward(scale)
        return x.view_as(x)

    @staticmethod
    def backward(ctx, grad):
        (scale,) = ctx.saved_tensors
        return grad * scale, None


def scale_gradient(x: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """Identity forward; backward multiplies the gradient of ``x [M, ...]`` by ``scale`` (a
    constant broadcast against ``x``: ``[M]`` for ``[M]``, ``[M, 1]`` for ``[M, C]``).

    Used for the near-camera gradient scaling of "Floaters No More" (Philip & Deschaintre,
    2023): a cell near a camera covers many of its pixels, so one view's rays pour gradient
    into it and it grows into a floater that explains that view alone; with each hit's
    gradient scaled by ``clamp((t / t0)^2, 0, 1)`` (``t`` its distance from the camera), the
    views that see the cell from afar, and through it, decide."""
    return _ScaleGradient.apply(x, scale.detach().to(x.dtype))


def transmittance(alpha: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Exclusive transmittance of each hit and what passes all of them.

    Args: ``alpha`` ``[R, K]`` (0 at padding).
    Returns: ``(T [R, K], T_final [R])`` with ``T[:, i] = Π_{j<i} (1 - α_j)``.
    Uses a product, not exp(-Σ log): binary alphas of exactly 1 must give exactly 0.
    """
    one_minus = 1 - alpha
    inclusive = torch.cumprod(one_minus, dim=1)
    ones = alpha.new_ones(alpha.shape[0], 1)
    excl = torch.cat([ones, inclusive[:, :-1]], dim=1)[:, :alpha.shape[1]]
    final = inclusive[:, -1] if alpha.shape[1] else ones[:, 0]
    return excl, final


def composite(weights: torch.Tensor, values: torch.Tensor, t_final: torch.Tensor,
              background: torch.Tensor | None = None) -> torch.Tensor:
    """``Σ_i w_i v_i + T_final · background``.

    Args: ``weights [R, K]``, ``values [R, K, C]``, ``t_final [R]``, ``background`` ``[C]`` or
        ``[R, C]`` (None: nothing behind).
    Returns: ``[R, C]``.
    """
    out = (weights[..., None] * values).sum(1)
    if background is not None:
        out = out + t_final[:, None] * background
    return out


def composite_packed(weights: torch.Tensor, values: torch.Tensor, ray: torch.Tensor, t_final: torch.Tensor,
                     background: torch.Tensor | None = None) -> torch.Tensor:
    """:func:`composite` over packed hits: ``Σ_{i of ray r} w_i v_i + T_final · background``.

    The hits that carry a value are a small part of a padded ``[R, K]`` layout (rays stop, most
    rows are short): summing them straight into their ray costs ``M x C`` instead of
    ``R x K x C``, in the forward and in the backward.

    Args: ``weights [M]``, ``values [M, C]``, ``ray [M]`` int64 ray of each hit, ``t_final [R]``,
        ``background`` ``[C]`` or ``[R, C]`` (None: nothing behind).
    Returns: ``[R, C]``.
    """
    R = t_final.shape[0]
    out = values.new_zeros(R, values.shape[1]).index_add(0, ray, weights[:, None] * values)
    if background is not None:
        out = out + t_final[:, None] * background
    return out


def transmittance_packed(alpha: torch.Tensor, start: torch.Tensor, count: torch.Tensor):
    """:func:`transmittance` over packed hits, ray by ray.

    Args: ``alpha [M]`` opacities, ray ``r``'s hits at ``start[r] .. start[r] + count[r] - 1``
        in depth order (``start, count [R]`` int64).
    Returns: ``(T [M], T_final [R])``, differentiable in ``alpha`` (compiled on the CPU, exact
    for opacities of 1; elsewhere :func:`transmittance_packed_reference`).
    """
    if alpha.device.type == "cpu" and alpha.dtype == torch.float32 and native.available():
        return _Transmit.apply(alpha, start.contiguous(), count.contiguous())
    return transmittance_packed_reference(alpha, start, count)


def transmittance_packed_reference(alpha, start, count):
    """Plain-torch :func:`transmittance_packed` (through the padded ``[R, K]`` layout)."""
    R = start.shape[0]
    K = int(count.max()) if R and alpha.numel() else 0
    ray = torch.repeat_interleave(torch.arange(R, device=alpha.device), count)
    lin = ray * K + torch.arange(alpha.shape[0], device=alpha.device) - start.index_select(0, ray)
    a = alpha.new_zeros(R * K).index_copy(0, lin, alpha).reshape(R, K)
    T, T_final = transmittance(a)
    return T.reshape(-1).index_select(0, lin), T_final


class _Transmit(torch.autograd.Function):
    @staticmethod
    def forward(ctx, alpha, start, count):
        a = alpha.detach().contiguous()
        T, Tf = native.transmit_forward(a, start, count)
        ctx.save_for_backward(a, start, count, T)
        return T, Tf

    @staticmethod
    def backward(ctx, gT, gTf):
        a, start, count, T = ctx.saved_tensors
        return native.transmit_backward(a, start, count, T, gT, gTf), None, None
