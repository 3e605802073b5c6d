"""Which rays the baker traces: a lattice of training sub-pixels as fine as the quads need.

The binary model is rendered (and the viewer draws) at ``s x s`` sub-samples per pixel of the
training images (``supersample``). Tracing all of them costs ``s^2`` rays per pixel whatever the
size of the quads in the picture: a 64^3 grid seen in a 1600-px photo has quads tens of pixels
wide, and almost every ray then lands on a quad that its neighbours already found. Here each
camera traces the sub-pixels on a square lattice of ``stride`` sub-pixels, with the stride chosen
from the quads the camera sees:

1. a *pilot* lattice of about :data:`PILOT_RAYS` rays finds the first opaque quads of the view;
2. their projected areas, one per pilot ray (so weighted by how much of the image each quad
   covers), give ``A10``, the area below which lie the quads of the smallest 10 % of the covered
   image;
3. the lattice spacing is half the side of such a quad, ``0.5 sqrt(A10)`` pixels, rounded down
   to whole sub-pixels (at least one): a quad of at least ``A10`` then holds about four lattice
   points, so it is all but surely found.

Every traced ray is one of the training sub-pixel rays (the lattice is a subset of them), so a
kept quad is always "the first opaque surface of some training sub-pixel". Quads that cover less
than a lattice cell in every view can be missed; the stride bounds how much of the image they
hold (about a tenth at most, much less in practice), and the bake benchmark checks the baked
asset against the binary model on held-out views.

Also here: the extra cameras on a sphere around bounded objects (:func:`sphere_cameras`).
"""

from __future__ import annotations

import math

import torch

from heritage_nerf.models.views import Camera
from heritage_nerf.models.visible import (  # noqa: F401  (public here too)
    _offset,
    lattice_rays,
    lattice_uv,
    projected_area,
    quad_world_corners,
)

PILOT_RAYS = 4096
"""Rays of a camera's pilot lattice (fewer when the image has fewer sub-pixels)."""
AREA_QUANTILE = 0.1
"""The stride is set for quads of this quantile of the area-weighted projected areas."""
SAMPLES_PER_SIDE = 2.0
"""Lattice points along the side of a quad of that area."""
MIN_PILOT_HITS = 32
"""Fewer opaque pilot hits than this: too little to judge, the camera traces every sub-pixel."""


def lattice_size(cam: Camera, supersample: int, stride: int, skip: int | None = None) -> int:
    """Number of rays of :func:`lattice_uv` (without building it)."""
    nx, ny = cam.width * supersample, cam.height * supersample
    xs, ys = range(_offset(stride, nx), nx, stride), range(_offset(stride, ny), ny, stride)
    n = len(xs) * len(ys)
    if skip is not None:
        px = sum(1 for i in xs if i >= _offset(skip, nx) and (i - _offset(skip, nx)) % skip == 0)
        py = sum(1 for i in ys if i >= _offset(skip, ny) and (i - _offset(skip, ny)) % skip == 0)
        n -= px * py
    return n


def pilot_stride(cam: Camera, supersample: int, rays: int = PILOT_RAYS) -> int:
    """Stride (sub-pixels) of a lattice with about ``rays`` points (1 for small images)."""
    return max(1, math.ceil(math.sqrt(cam.width * cam.height * supersample ** 2 / rays)))


def choose_stride(areas: torch.Tensor, supersample: int, max_stride: int) -> int:
    """Lattice stride (sub-pixels) for a view whose pilot rays' first opaque quads have projected
    areas ``areas [M]`` (pixels²): ``floor(s sqrt(A10) / 2)`` clamped to ``[1, max_stride]``
    (module docstring); 1 when there are fewer than :data:`MIN_PILOT_HITS` of them."""
    if areas.numel() < MIN_PILOT_HITS:
        return 1
    a = torch.quantile(areas.double().clamp(max=1e12), AREA_QUANTILE).item()
    k = math.floor(supersample * math.sqrt(max(a, 0.0)) / SAMPLES_PER_SIDE)
    return int(min(max(1, k), max_stride))


# ------------------------------------------------------------------ extra views of bounded objects
def look_at(eye: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``[4, 4]`` camera-to-world (OpenGL axes: the camera looks along -z) at ``eye`` facing
    ``target``; the up hint is +z, or +y when looking along z."""
    z = eye - target
    z = z / z.norm()
    up = torch.tensor([0.0, 0.0, 1.0]) if abs(float(z[2])) < 0.99 else torch.tensor([0.0, 1.0, 0.0])
    x = torch.linalg.cross(up, z)
    x = x / x.norm()
    y = torch.linalg.cross(z, x)
    c2w = torch.eye(4)
    c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3] = x, y, z, eye
    return c2w


def sphere_cameras(centre: torch.Tensor, radius: float, template: Camera, n: int) -> list[Camera]:
    """``n`` cameras on a Fibonacci sphere of ``radius`` around ``centre``, looking at it, with
    the intrinsics and size of ``template`` (no lens distortion)."""
    cams = []
    golden = math.pi * (3.0 - math.sqrt(5.0))
    centre = torch.as_tensor(centre, dtype=torch.float32).cpu()
    for i in range(n):
        z = 1.0 - 2.0 * (i + 0.5) / n
        r = math.sqrt(max(0.0, 1.0 - z * z))
        d = torch.tensor([r * math.cos(golden * i), r * math.sin(golden * i), z])
        cams.append(Camera(look_at(centre + radius * d, centre), template.intrinsics.float().cpu(),
                           template.width, template.height))
    return cams
