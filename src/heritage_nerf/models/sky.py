"""The sky: an opaque, textured cube where the contracted grid ends.

A ray that leaves a contracted grid without meeting an opaque surface used to end on one learned
constant colour. Outdoors that is the sky, and a sky is not one colour: blue overhead, white at
the horizon, brighter towards the sun. With a constant behind it, the model paints the sky each
training photo saw onto shell quads that only that photo's directions explain, and every other
camera sees them as shards (the sceaux castle: `docs/real-captures.md`, "The sky").

Here every ray that gets through ends on the cube ``|x - centre|_inf = half`` (the grid's outer
boundary, ``far`` radii out), whose faces carry the same 8 texture features as the quads, decoded by
the same colour MLP with the ray's direction. The features live on a lattice of ``nodes x nodes``
points per face and are read bilinearly, so the bake writes the cube as ordinary opaque quads
(:func:`face_quads`, :func:`bake_texels`) whose texel centres are lattice points: the viewer, the
glb and the MobileNeRF export draw the sky the model was trained with, and no viewer needs to know
it exists. Faces are numbered ``2 * axis + (side > 0)``; on face ``(a, side)`` the quad
coordinates are ``s`` along axis ``(a + 1) % 3`` and ``t`` along ``(a + 2) % 3``, from -half to +half.
"""

from __future__ import annotations

import math

import torch
from torch import nn


def exit_points(centre: torch.Tensor, half: float, origins: torch.Tensor, dirs: torch.Tensor):
    """Where rays leave the cube ``centre +- half`` (origins inside it, or outside: the far side).

    Args: ``centre [3]``, ``half`` world half-size, ``origins, dirs [R, 3]`` (dirs non-zero).
    Returns: ``(face [R] int64, s [R], t [R], dist [R])``: the face, the quad coordinates in
    [0, 1] on it and the distance along ``dirs`` (world units for unit ``dirs``).
    """
    y = (origins - centre.to(origins)) / half
    d = torch.where(dirs.abs() < 1e-12, torch.full_like(dirs, 1e-12), dirs)
    t_axis = (torch.sign(d) - y) / d  # [R, 3] where each axis's far plane is crossed (>= 0 inside)
    dist, axis = t_axis.min(1)
    p = y + dist[:, None] * d
    side = (d.gather(1, axis[:, None])[:, 0] > 0).long()
    face = 2 * axis + side
    b = (axis + 1) % 3
    c = (axis + 2) % 3
    s = ((p.gather(1, b[:, None])[:, 0] + 1) / 2).clamp(0, 1)
    t = ((p.gather(1, c[:, None])[:, 0] + 1) / 2).clamp(0, 1)
    return face, s, t, dist * half


def face_point(face: torch.Tensor, s: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """``[M, 3]`` points of the unit cube ``[-1, 1]^3`` at quad coordinates ``(s, t)`` ``[M]`` of
    faces ``face [M]`` (the inverse of :func:`exit_points`' face coordinates)."""
    axis = face // 2
    side = (face % 2).to(s.dtype) * 2 - 1
    p = torch.zeros(face.shape[0], 3, dtype=s.dtype, device=s.device)
    p.scatter_(1, axis[:, None], side[:, None])
    p.scatter_(1, ((axis + 1) % 3)[:, None], (2 * s - 1)[:, None])
    p.scatter_(1, ((axis + 2) % 3)[:, None], (2 * t - 1)[:, None])
    return p


def quantize8(f: torch.Tensor) -> torch.Tensor:
    """Features in [0, 1] rounded to 8 bits with a straight-through gradient, feature 0 at least
    1/255 (the asset marks occupied texels by ``feat0.R >= 1``; bake/textures)."""
    q = torch.round(f * 255)
    q = torch.cat([q[..., :1].clamp(min=1), q[..., 1:]], dim=-1)
    return f + (q / 255 - f).detach()


class Sky(nn.Module):
    """Texture features on the faces of the cube ``centre +- half`` (world).

    Args: ``centre [3]``, ``half`` (world), ``nodes`` lattice points per face side (>= 2),
        ``features`` per point (the texture features' width, 8).
    """

    def __init__(self, centre, half: float, nodes: int, features: int = 8):
        super().__init__()
        if nodes < 2:
            raise ValueError(f"the sky needs at least 2 lattice points per face side, got {nodes}")
        self.register_buffer("centre", torch.as_tensor(centre, dtype=torch.float32).reshape(3).clone())
        self.half = float(half)
        self.nodes = int(nodes)
        # features start at 0.5 (logit 0): a grey the colour MLP turns into whatever it first learns
        self.logits = nn.Parameter(torch.zeros(6, nodes, nodes, features))

    def lattice(self, quantize: bool = False) -> torch.Tensor:
        """``[6, n, n, F]`` features in [0, 1] at the lattice points (``[face, t, s]``), rounded to
        8 bits with ``quantize`` (what the asset stores)."""
        f = torch.sigmoid(self.logits)
        return quantize8(f) if quantize else f

    def at(self, face: torch.Tensor, s: torch.Tensor, t: torch.Tensor, quantize: bool = False) -> torch.Tensor:
        """``[M, F]`` features at quad coordinates ``(s, t)`` ``[M]`` of faces ``face [M]``:
        bilinear between the four lattice points around each."""
        lat = self.lattice(quantize)
        n = self.nodes
        x, y = s * (n - 1), t * (n - 1)
        i0 = x.detach().floor().clamp(0, n - 2).long()
        j0 = y.detach().floor().clamp(0, n - 2).long()
        wx, wy = (x - i0).clamp(0, 1)[:, None], (y - j0).clamp(0, 1)[:, None]
        flat = lat.reshape(6 * n * n, -1)
        base = face * n * n

        def g(j, i):
            return flat.index_select(0, base + j * n + i)

        return ((1 - wy) * ((1 - wx) * g(j0, i0) + wx * g(j0, i0 + 1))
                + wy * ((1 - wx) * g(j0 + 1, i0) + wx * g(j0 + 1, i0 + 1)))

    def features(self, origins: torch.Tensor, dirs: torch.Tensor, quantize: bool = False) -> torch.Tensor:
        """``[R, F]`` features where rays ``origins, dirs [R, 3]`` leave the cube."""
        face, s, t, _ = exit_points(self.centre, self.half, origins, dirs)
        return self.at(face, s, t, quantize)

    def distance(self, origins: torch.Tensor, dirs: torch.Tensor) -> torch.Tensor:
        """``[R]`` distance along ``dirs`` to where each ray leaves the cube."""
        return exit_points(self.centre, self.half, origins, dirs)[3]


@torch.no_grad()
def mean_colour(sky: Sky, colour_mlp) -> torch.Tensor:
    """``[3]`` the sky's mean colour: every lattice point decoded by ``colour_mlp`` (models/mlps
    ``ColourMLP``) as seen from the cube's centre. What a viewer shows where it hides the sky
    (orthographic views, a camera outside the cube): the asset's ``background``."""
    n = sky.nodes
    r = torch.linspace(0, 1, n, device=sky.logits.device)
    tt, ss = torch.meshgrid(r, r, indexing="ij")
    face = torch.arange(6, device=r.device).repeat_interleave(n * n)
    p = face_point(face, ss.reshape(-1).repeat(6), tt.reshape(-1).repeat(6))
    f = sky.lattice().reshape(6 * n * n, -1)
    return colour_mlp.rgb(f, torch.nn.functional.normalize(p, dim=-1)).mean(0)


def face_quads(sky: Sky, per_side: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The cube as ``6 * per_side^2`` flat quads: ``(corners [Q, 4, 3]`` world V00, V10, V11, V01,
    ``(face, a, b) [Q, 3]`` int64: face, column and row of each quad on it)``, face-major, rows
    then columns."""
    k = per_side
    f, b, a = torch.meshgrid(torch.arange(6), torch.arange(k), torch.arange(k), indexing="ij")
    f, a, b = f.reshape(-1), a.reshape(-1), b.reshape(-1)
    s0, t0 = a.double() / k, b.double() / k
    s1, t1 = (a + 1).double() / k, (b + 1).double() / k
    cs = [(s0, t0), (s1, t0), (s1, t1), (s0, t1)]  # V00, V10, V11, V01
    pts = torch.stack([face_point(f, s, t) for s, t in cs], 1)  # [Q, 4, 3] unit cube
    corners = pts * sky.half + sky.centre.double().cpu()
    return corners, torch.stack([f, a, b], 1)


@torch.no_grad()
def bake_texels(sky: Sky, per_side: int, patch: int) -> torch.Tensor:
    """``[Q, P, P, F]`` uint8 texel features of :func:`face_quads`' quads, indexed ``[q, l, k]``
    (texel ``(k, l)`` at quad coordinates ``(k, l) / (P - 1)``, bake/textures' convention).
    With ``per_side * (patch - 1)`` a multiple of ``nodes - 1`` (:func:`quads_per_side`) every
    lattice point is a texel centre and the asset reads exactly the model's sky; otherwise the
    lattice is resampled bilinearly."""
    _, fab = face_quads(sky, per_side)
    Q = fab.shape[0]
    r = torch.arange(patch, dtype=torch.float64) / (patch - 1)
    ll, kk = torch.meshgrid(r, r, indexing="ij")
    s = (fab[:, 1, None].double() + kk.reshape(1, -1)) / per_side  # [Q, P*P]
    t = (fab[:, 2, None].double() + ll.reshape(1, -1)) / per_side
    face = fab[:, 0, None].expand_as(s)
    dev = sky.logits.device
    f = sky.at(face.reshape(-1).to(dev), s.reshape(-1).float().to(dev), t.reshape(-1).float().to(dev))
    q = torch.round(f * 255).clamp(0, 255)
    q[:, 0] = q[:, 0].clamp(min=1)
    return q.to(torch.uint8).reshape(Q, patch, patch, -1).cpu()


def quads_per_side(nodes: int, patch: int, most: int = 32) -> int:
    """Quads per face side whose texel lattice holds the sky's lattice points, so that the asset
    (read bilinearly between texels, as the viewer does) is exactly the model's piecewise-bilinear
    sky: the fewest ``k`` with ``k (patch - 1)`` a multiple of ``nodes - 1``. Above ``most``, the
    fewest that hold as many texels as the lattice has points (the lattice then resampled)."""
    k = math.lcm(nodes - 1, patch - 1) // (patch - 1)
    return k if k <= most else max(1, -(-(nodes - 1) // (patch - 1)))
