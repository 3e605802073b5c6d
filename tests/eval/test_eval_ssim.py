"""SSIM: hand-computed cases and agreement with scikit-image."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.ndimage import gaussian_filter
from skimage.metrics import structural_similarity

from heritage_nerf.eval import ssim
from heritage_nerf.eval.ssim import gaussian_kernel, ssim_map

C1, C2 = 0.01**2, 0.03**2
# Measured: |ours - skimage| ~1e-14 (both float64; skimage crops the same 5-px border that
# 'valid' convolution drops, so there is no border difference to allow for).
SK_TOL = 1e-6


def skimage_ssim(a: torch.Tensor, b: torch.Tensor) -> float:
    return structural_similarity(a.double().numpy(), b.double().numpy(), gaussian_weights=True,
                                 sigma=1.5, use_sample_covariance=False, data_range=1.0,
                                 channel_axis=-1)


def smooth_random(h: int, w: int, seed: int) -> torch.Tensor:
    """[H,W,3] textured image in [0,1]: blurred noise, so windows hold real structure."""
    rng = np.random.default_rng(seed)
    img = gaussian_filter(rng.uniform(size=(h, w, 3)), sigma=(2, 2, 0))
    img = (img - img.min()) / (img.max() - img.min())
    return torch.from_numpy(img)


def test_kernel_is_normalised_gaussian():
    g = gaussian_kernel()
    assert g.shape == (11,)
    assert float(g.sum()) == pytest.approx(1.0, abs=1e-15)
    assert int(g.argmax()) == 5
    ratio = float(g[6] / g[5])  # exp(-1 / (2 sigma^2))
    assert ratio == pytest.approx(np.exp(-1 / (2 * 1.5**2)), rel=1e-12)


def test_identical_is_one():
    x = smooth_random(40, 50, 0)
    assert ssim(x, x) == pytest.approx(1.0, abs=1e-12)
    assert ssim(x.float(), x.float()) == pytest.approx(1.0, abs=1e-7)


@pytest.mark.parametrize("a,c", [(0.5, 0.1), (0.2, 0.6), (0.0, 1.0)])
def test_constant_offset_closed_form(a, c):
    # Flat images: variances and covariance vanish, so cs = C2/C2 = 1 and only luminance is left.
    x = torch.full((20, 24, 3), a, dtype=torch.float64)
    y = x + c
    expected = (2 * a * (a + c) + C1) / (a**2 + (a + c) ** 2 + C1)
    assert ssim(x, y) == pytest.approx(expected, abs=1e-12)
    assert ssim_map(x, y).shape == (10, 14, 3)


def test_offset_of_texture_is_luminance_term():
    # y = x + c has the same (co)variances as x, so cs == 1 and SSIM is the luminance term,
    # whose local means we compute independently with scipy's Gaussian filter.
    x = smooth_random(32, 32, 1) * 0.5
    c = 0.3
    mu = gaussian_filter(x.numpy(), sigma=(1.5, 1.5, 0), truncate=3.5)[5:-5, 5:-5]
    lum = (2 * mu * (mu + c) + C1) / (mu**2 + (mu + c) ** 2 + C1)
    got = ssim_map(x, x + c).numpy()
    np.testing.assert_allclose(got, lum, atol=1e-10)


def test_matches_skimage_on_synthetic_pair():
    x = smooth_random(64, 80, 2)
    y = (x + 0.1 * torch.from_numpy(np.random.default_rng(3).standard_normal(x.shape))).clamp(0, 1)
    assert abs(ssim(x, y) - skimage_ssim(x, y)) < SK_TOL
    # float32 inputs are promoted to float64 inside, so they agree just as well.
    assert abs(ssim(x.float(), y.float()) - skimage_ssim(x.float(), y.float())) < 1e-5


@pytest.mark.shared_data
@pytest.mark.parametrize("other", ["p0", "p1"])
def test_matches_skimage_on_lpips_examples(lpips_examples, load_rgb01, other):
    ref, img = load_rgb01(lpips_examples["ref"]), load_rgb01(lpips_examples[other])
    assert abs(ssim(ref, img) - skimage_ssim(ref, img)) < SK_TOL


@pytest.mark.shared_data
def test_matches_skimage_on_lego_views(datasets_dir, load_rgb01):
    test_dir = datasets_dir / "nerf_synthetic" / "lego" / "test"
    views = [test_dir / "r_0.png", test_dir / "r_8.png"]
    if not all(v.is_file() for v in views):
        pytest.skip(f"lego test views not found in {test_dir}")
    # Half resolution keeps the test fast; real photographic content on a white background.
    a, b = (load_rgb01(v)[::2, ::2] for v in views)
    ours = ssim(a, b)
    assert 0.0 < ours < 1.0
    assert abs(ours - skimage_ssim(a, b)) < SK_TOL


def test_rejects_bad_shapes():
    with pytest.raises(ValueError, match="equal shape"):
        ssim(torch.zeros(16, 16, 3), torch.zeros(16, 17, 3))
    with pytest.raises(ValueError, match="at least 11x11"):
        ssim(torch.zeros(8, 16, 3), torch.zeros(8, 16, 3))
