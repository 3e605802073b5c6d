"""Which points the training cameras can see at all: frustum and near-plane tests.

Occupancy-grid methods (Instant-NGP's ``mark_untrained_density_grid``, nerfacc's
``mark_invisible_cells``) never search a cell that no training image looks at: nothing can
teach it anything, and whatever it holds only shows up as a floater from a new viewpoint.
A point ``x`` is *seen* by camera ``i`` when, in that camera's frame (OpenGL axes, looking
along ``-z``), it lies at depth ``z = -(R^T (x - o))_z`` at least ``near`` and projects inside the
image grown by ``margin`` pixels on every side:

    u = fx * x_c / z + cx,   v = -fy * y_c / z + cy,   -margin <= u <= W + margin (same for v).

Lens distortion is ignored (a margin covers it: phone and DSLR distortion moves the image
border by a few percent).
"""

from __future__ import annotations

import torch


def views_seeing(points: torch.Tensor, c2w: torch.Tensor, intrinsics: torch.Tensor, width: int,
                 height: int, near: float = 0.0, margin: float = 0.0, chunk: int = 1 << 16) -> torch.Tensor:
    """How many cameras see each point.

    Args:
        points: ``[P, 3]`` world points.
        c2w: ``[N, 4, 4]`` (or ``[N, 3, 4]``) camera-to-world, OpenGL axes.
        intrinsics: ``[N, 4]`` ``(fx, fy, cx, cy)`` in pixels of ``width x height`` images.
        near: points nearer than this (along the camera's axis) are not seen.
        margin: pixels added to each side of the image.
    Returns: ``[P]`` int64 counts.
    """
    R = c2w[:, :3, :3].to(points.dtype)  # [N, 3, 3]
    o = c2w[:, :3, 3].to(points.dtype)  # [N, 3]
    fx, fy, cx, cy = intrinsics.to(points.dtype).unbind(-1)
    out = torch.zeros(points.shape[0], dtype=torch.int64, device=points.device)
    for s in range(0, points.shape[0], chunk):
        p = points[s:s + chunk]
        rel = p[None, :, :] - o[:, None, :]  # [N, C, 3]
        cam = torch.einsum("nji,ncj->nci", R, rel)  # R^T (x - o): camera coordinates
        z = -cam[..., 2]
        zs = z.clamp(min=1e-9)
        u = fx[:, None] * cam[..., 0] / zs + cx[:, None]
        v = -fy[:, None] * cam[..., 1] / zs + cy[:, None]
        seen = (z >= max(near, 1e-9)) & (u >= -margin) & (u <= width + margin) \
            & (v >= -margin) & (v <= height + margin)
        out[s:s + chunk] = seen.sum(0)
    return out
