"""render/raster: binned ray casting against a brute force over every (ray, triangle) pair."""

from __future__ import annotations

import math

import pytest
import torch

from heritage_nerf.bake.visibility import look_at
from heritage_nerf.functional.quads import ray_triangle
from heritage_nerf.models.views import Camera, camera_ray_batch
from heritage_nerf.render.raster import cast


def _camera(eye=(0.0, -3.0, 0.5), size=(24, 18), f=20.0, target=(0.0, 0.0, 0.0)) -> Camera:
    c2w = look_at(torch.tensor(eye), torch.tensor(target))
    w, h = size
    return Camera(c2w, torch.tensor([f, f, w / 2, h / 2]), w, h)


def _brute(tris, o, d, accept=None, near=1e-6):
    R, T = o.shape[0], tris.shape[0]
    oo = o[:, None].expand(R, T, 3).reshape(-1, 3).double()
    dd = d[:, None].expand(R, T, 3).reshape(-1, 3).double()
    p = tris[None].expand(R, T, 3, 3).reshape(-1, 3, 3).double()
    t, b1, b2 = ray_triangle(oo, dd, p[:, 0], p[:, 1], p[:, 2])
    hit = (b1 >= 0) & (b2 >= 0) & (b1 + b2 <= 1) & (t > near)
    tri = torch.arange(T).repeat(R)
    if accept is not None:
        hit &= accept(tri, b1.float(), b2.float())
    t = torch.where(hit, t, torch.full_like(t, math.inf)).reshape(R, T)
    best_t, best = t.min(1)
    return torch.where(torch.isinf(best_t), torch.full_like(best, -1), best), best_t


def test_single_triangle_hand_case():
    cam = _camera(eye=(0.0, 0.0, 2.0), size=(3, 3), f=3.0)  # looks down -z from z = 2
    tri = torch.tensor([[[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [-1.0, 1.0, 0.0]]])
    o, d = camera_ray_batch(cam, "cpu")
    idx, t, b1, b2 = cast(tri, cam.c2w, o, d, (3, 3))
    centre = 4  # pixel (1, 1): the ray straight down, hits (0, 0, 0) at t = 2
    assert idx[centre] == 0 and abs(float(t[centre]) - 2.0) < 1e-5
    assert abs(float(b1[centre]) - 0.5) < 1e-5 and abs(float(b2[centre]) - 0.5) < 1e-5
    # the top-right pixel (x right, y up in the world = row 0, column 2) is beyond the hypotenuse
    assert idx[2] == -1 and math.isinf(float(t[2]))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_brute_force(seed):
    g = torch.Generator().manual_seed(seed)
    T = 300
    centres = torch.rand(T, 1, 3, generator=g) * 2 - 1
    tris = centres + 0.3 * (torch.rand(T, 3, 3, generator=g) - 0.5)
    cam = _camera()
    o, d = camera_ray_batch(cam, "cpu", 2)
    accept = lambda tri, b1, b2: (tri % 3 != 0) | (b1 < 0.5)  # noqa: E731  (a 'discard' rule)
    want_idx, want_t = _brute(tris, o, d, accept)
    for max_pairs in (1 << 22, 97):  # one chunk, and many small ones
        idx, t, _, _ = cast(tris, cam.c2w, o, d, (cam.width, cam.height), accept, max_pairs=max_pairs)
        clear = torch.isinf(want_t) | ((t - want_t.float()).abs() < 1e-4)
        assert bool(clear.all())
        same = idx == want_idx
        assert same.float().mean() > 0.995  # ties within float error may pick either triangle
        assert bool((idx >= 0).eq(want_idx >= 0).all())


def test_triangle_across_the_near_plane_and_behind():
    cam = _camera(eye=(0.0, 0.0, 0.0), size=(8, 8), f=8.0, target=(0.0, 1.0, 0.0))
    o, d = camera_ray_batch(cam, "cpu")
    fwd = -cam.c2w[:3, 2]
    right = cam.c2w[:3, 0]
    # a big triangle from behind the camera to far in front, and one entirely behind
    across = torch.stack([-2 * fwd - 5 * right, 6 * fwd - 5 * right, 6 * fwd + 5 * right + 5 * cam.c2w[:3, 1]])
    behind = torch.stack([-fwd - right, -fwd + right, -fwd + cam.c2w[:3, 1]])
    tris = torch.stack([across, behind])
    idx, t, _, _ = cast(tris, cam.c2w, o, d, (8, 8))
    want_idx, want_t = _brute(tris, o, d)
    assert bool((idx == want_idx).all()) and bool((want_idx != 1).all())


def test_no_triangles_and_no_hits():
    cam = _camera(size=(4, 4))
    o, d = camera_ray_batch(cam, "cpu")
    idx, t, _, _ = cast(torch.zeros(0, 3, 3), cam.c2w, o, d, (4, 4))
    assert bool((idx == -1).all()) and bool(torch.isinf(t).all())
    far_away = torch.tensor([[[50.0, 50, 50], [51, 50, 50], [50, 51, 50]]])
    idx, _, _, _ = cast(far_away, cam.c2w, o, d, (4, 4))
    assert bool((idx == -1).all())
