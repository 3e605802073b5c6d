"""Pixels to rays, and rays against boxes.

Conventions: ``c2w`` camera-to-world in OpenGL axes (x right, y up, looking along -z); pixel
``(u, v)`` has its centre at ``(u + 0.5, v + 0.5)``; distortion is OpenCV's ``(k1, k2, p1, p2)``
on normalised coordinates (x right, y down), so it is removed before flipping to OpenGL axes.
"""

from __future__ import annotations

import torch


def undistort(xd: torch.Tensor, yd: torch.Tensor, dist: torch.Tensor, iters: int = 10):
    """Invert OpenCV radial-tangential distortion by fixed-point iteration.

    Args: ``xd, yd`` ``[B]`` distorted normalised coordinates; ``dist`` ``[B, 4]`` (k1, k2, p1, p2).
    Returns: ``(x, y)`` ``[B]`` undistorted normalised coordinates. Converges for the mild lens
    distortion of phone and DSLR captures (|k1| < ~0.3).
    """
    k1, k2, p1, p2 = dist.unbind(-1)
    x, y = xd.clone(), yd.clone()
    for _ in range(iters):
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2 * r2
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        x = (xd - dx) / radial
        y = (yd - dy) / radial
    return x, y


def camera_rays(c2w: torch.Tensor, intrinsics: torch.Tensor, uv: torch.Tensor,
                distortion: torch.Tensor | None = None):
    """World-space rays through pixel positions.

    Args:
        c2w: ``[B, 4, 4]`` (or ``[B, 3, 4]``) camera-to-world, OpenGL axes.
        intrinsics: ``[B, 4]`` ``(fx, fy, cx, cy)`` in pixels.
        uv: ``[B, 2]`` continuous pixel positions (pixel centres are at ``+0.5``).
        distortion: ``[B, 4]`` OpenCV ``(k1, k2, p1, p2)`` or ``None``.

    Returns: ``(origins [B, 3], dirs [B, 3])``, dirs of unit length.
    """
    fx, fy, cx, cy = intrinsics.unbind(-1)
    x = (uv[:, 0] - cx) / fx
    y = (uv[:, 1] - cy) / fy  # OpenCV: y down
    if distortion is not None:
        x, y = undistort(x, y, distortion)
    d_cam = torch.stack([x, -y, -torch.ones_like(x)], dim=-1)  # OpenGL: y up, looking along -z
    d = torch.einsum("bij,bj->bi", c2w[:, :3, :3], d_cam)
    d = d / d.norm(dim=-1, keepdim=True)
    return c2w[:, :3, 3].expand_as(d).contiguous(), d


def pixel_grid(height: int, width: int, device=None, subsample: int = 1) -> torch.Tensor:
    """``[H*W*s*s, 2]`` pixel positions in raster order; with ``subsample = s`` each pixel is
    split into an ``s x s`` grid of sub-pixel centres (consecutive entries of one pixel)."""
    ys, xs = torch.meshgrid(torch.arange(height, device=device, dtype=torch.float32),
                            torch.arange(width, device=device, dtype=torch.float32), indexing="ij")
    base = torch.stack([xs, ys], dim=-1).reshape(-1, 1, 2)
    return (base + subpixel_offsets(subsample, device)[None]).reshape(-1, 2)


def subpixel_offsets(s: int, device=None) -> torch.Tensor:
    """``[s*s, 2]`` offsets of an ``s x s`` grid of sub-pixel centres inside a unit pixel.
    ``s = 1`` gives the centre ``(0.5, 0.5)``; ``s = 2`` gives ``0.25`` and ``0.75``."""
    r = (torch.arange(s, device=device, dtype=torch.float32) + 0.5) / s
    gy, gx = torch.meshgrid(r, r, indexing="ij")
    return torch.stack([gx, gy], dim=-1).reshape(-1, 2)


def ray_box(origins: torch.Tensor, dirs: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor,
            near: float = 0.0):
    """Slab test: the part ``[t_near, t_far]`` of each ray inside the box ``[lo, hi]``.

    Args: ``origins, dirs`` ``[B, 3]``; ``lo, hi`` ``[3]``; ``near``: minimum t.
    Returns: ``(t_near [B], t_far [B])``; rays that miss get ``t_far <= t_near``.
    """
    safe = torch.where(dirs.abs() > 1e-12, dirs, torch.full_like(dirs, 1e-12))
    inv = 1.0 / safe
    t0 = (lo - origins) * inv
    t1 = (hi - origins) * inv
    t_near = torch.minimum(t0, t1).amax(-1).clamp(min=near)
    t_far = torch.maximum(t0, t1).amin(-1)
    return t_near, t_far
