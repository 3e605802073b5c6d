"""functional/rays: pixels to rays (OpenGL axes, OpenCV distortion), ray / box, pixel grids."""

from __future__ import annotations

import math

import torch

from heritage_nerf.functional import rays

K = torch.tensor([[10.0, 10.0, 5.0, 5.0]])


def _rays(uv, c2w=None, dist=None):
    uv = torch.as_tensor(uv, dtype=torch.float32).reshape(-1, 2)
    B = uv.shape[0]
    c2w = torch.eye(4).expand(B, 4, 4) if c2w is None else c2w.expand(B, 4, 4)
    return rays.camera_rays(c2w, K.expand(B, 4), uv, None if dist is None else dist.expand(B, 4))


def test_camera_rays_hand_camera():
    s = 1 / math.sqrt(2)
    o, d = _rays([[5.0, 5.0], [15.0, 5.0], [5.0, 15.0], [-5.0, -5.0]])
    r = 1 / math.sqrt(3)
    want = torch.tensor([[0.0, 0, -1], [s, 0, -s], [0, -s, -s], [-r, r, -r]])
    assert torch.allclose(d, want, atol=1e-6)
    assert torch.allclose(d.norm(dim=-1), torch.ones(4))
    assert torch.equal(o, torch.zeros(4, 3))


def test_pixel_below_centre_points_down():
    _, d = _rays([[5.0, 7.0], [5.0, 3.0]])  # raster v grows downwards, OpenGL y up
    assert float(d[0, 1]) < 0 < float(d[1, 1])
    assert abs(float(d[0, 0])) < 1e-7


def test_camera_rays_apply_pose():
    # rotation by +90 degrees about y maps the camera's -z to world -x; translation is the origin
    c2w = torch.tensor([[0.0, 0, 1, 1], [0, 1, 0, 2], [-1, 0, 0, 3], [0, 0, 0, 1]])
    o, d = _rays([[5.0, 5.0], [15.0, 5.0]], c2w)
    s = 1 / math.sqrt(2)
    assert torch.allclose(o, torch.tensor([[1.0, 2, 3]]).expand(2, 3))
    # camera (1, 0, -1)/sqrt2 -> world (-1, 0, -1)/sqrt2
    assert torch.allclose(d, torch.tensor([[-1.0, 0, 0], [-s, 0, -s]]), atol=1e-6)
    # a [B, 3, 4] pose works the same
    o2, d2 = rays.camera_rays(c2w[:3].expand(2, 3, 4), K.expand(2, 4), torch.tensor([[5.0, 5.0], [15.0, 5.0]]))
    assert torch.allclose(d2, d) and torch.allclose(o2, o)


def _distort(x, y, k1, k2, p1, p2):
    """OpenCV's forward radial-tangential model on normalised coordinates."""
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 * r2
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return xd, yd


def test_undistort_inverts_opencv_distortion():
    g = torch.Generator().manual_seed(0)
    B = 400
    x = (torch.rand(B, generator=g, dtype=torch.float64) - 0.5) * 0.9
    y = (torch.rand(B, generator=g, dtype=torch.float64) - 0.5) * 0.9
    for k in [(0.1, -0.02, 0.001, -0.002), (-0.15, 0.03, -0.003, 0.002), (0.0, 0.0, 0.0, 0.0)]:
        dist = torch.tensor(k, dtype=torch.float64).expand(B, 4)
        xd, yd = _distort(x, y, *k)
        xu, yu = rays.undistort(xd, yd, dist)
        assert torch.allclose(xu, x, atol=1e-5) and torch.allclose(yu, y, atol=1e-5), k
        if any(k):
            assert float((xd - x).abs().max()) > 1e-3  # the distortion was real


def test_camera_rays_remove_distortion():
    # a pixel whose distorted position corresponds to the undistorted normalised point (0.3, -0.2)
    k = (0.1, -0.02, 0.001, -0.002)
    xd, yd = _distort(torch.tensor(0.3), torch.tensor(-0.2), *k)
    uv = torch.tensor([[10 * float(xd) + 5, 10 * float(yd) + 5]])
    _, d = _rays(uv, dist=torch.tensor([k]))
    want = torch.tensor([[0.3, 0.2, -1.0]])  # OpenCV y down -> OpenGL y up
    assert torch.allclose(d, want / want.norm(), atol=1e-5)
    _, d0 = _rays(uv)
    assert not torch.allclose(d0, d, atol=1e-3)


def test_ray_box_hand_cases():
    lo, hi = torch.zeros(3), torch.ones(3)
    o = torch.tensor([[-1.0, 0.5, 0.5], [0.5, 0.5, 0.5], [-1.0, 2.0, 0.5], [2.0, 0.5, 0.5], [-1.0, -1, -1]])
    d = torch.tensor([[1.0, 0, 0], [0, 0, 1], [1, 0, 0], [1, 0, 0], [1, 1, 1]])
    d[4] /= math.sqrt(3)
    tn, tf = rays.ray_box(o, d, lo, hi)
    assert torch.allclose(tn[:2], torch.tensor([1.0, 0.0])) and torch.allclose(tf[:2], torch.tensor([2.0, 0.5]))
    assert float(tf[2]) <= float(tn[2]) and float(tf[3]) <= float(tn[3])  # misses
    assert torch.allclose(tn[4], torch.tensor(math.sqrt(3)))
    assert torch.allclose(tf[4], torch.tensor(2 * math.sqrt(3)))
    # a direction of length 2 halves t; near clips the start
    tn, tf = rays.ray_box(o[:1], 2 * d[:1], lo, hi)
    assert torch.allclose(tn, torch.tensor([0.5])) and torch.allclose(tf, torch.tensor([1.0]))
    tn, tf = rays.ray_box(o[:1], d[:1], lo, hi, near=1.5)
    assert torch.allclose(tn, torch.tensor([1.5])) and torch.allclose(tf, torch.tensor([2.0]))
    # negative directions and a box away from the origin
    tn, tf = rays.ray_box(torch.tensor([[5.0, 2.5, 2.5]]), torch.tensor([[-1.0, 0, 0]]),
                          torch.full((3,), 2.0), torch.full((3,), 3.0))
    assert torch.allclose(tn, torch.tensor([2.0])) and torch.allclose(tf, torch.tensor([3.0]))


def test_subpixel_offsets():
    assert rays.subpixel_offsets(1).tolist() == [[0.5, 0.5]]
    assert rays.subpixel_offsets(2).tolist() == [[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]]
    s3 = rays.subpixel_offsets(3)
    assert s3.shape == (9, 2) and torch.allclose(s3.mean(0), torch.tensor([0.5, 0.5]))


def test_pixel_grid_raster_order_and_subsamples():
    g = rays.pixel_grid(2, 3)
    assert g.tolist() == [[0.5, 0.5], [1.5, 0.5], [2.5, 0.5], [0.5, 1.5], [1.5, 1.5], [2.5, 1.5]]
    g2 = rays.pixel_grid(2, 3, subsample=2)
    assert g2.shape == (24, 2)
    # pixel (1, 0): entries 4..7, its four sub-pixel centres
    assert g2[4:8].tolist() == [[1.25, 0.25], [1.75, 0.25], [1.25, 0.75], [1.75, 0.75]]
    # groups of 4 average to the pixel centres
    assert torch.allclose(g2.reshape(6, 4, 2).mean(1), g)
