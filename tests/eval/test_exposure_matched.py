"""exposure_matched_psnr: an affine colour map fitted on the left half, scored on the right."""

import math

import pytest
import torch

from heritage_nerf.eval import exposure_matched_psnr


def _photo(h=8, w=10, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(h, w, 3, generator=g) * 0.6 + 0.2  # inside [0.2, 0.8]: no clamping


def test_an_exposure_change_is_undone_exactly():
    gt = _photo()
    # the render is the photo at another exposure and white balance: pred = 0.5 gt + (0.1, 0, 0.05)
    pred = gt * 0.5 + torch.tensor([0.1, 0.0, 0.05])
    r = exposure_matched_psnr(pred, gt, ridge=0.0)
    assert r["psnr_matched"] > 100  # the map found is gt = 2 (pred - offset): exact up to rounding
    right = (pred[:, 5:] - gt[:, 5:]).double().pow(2).mean()
    assert r["psnr_right"] == pytest.approx(-10 * math.log10(float(right)), abs=1e-9)


def test_only_the_right_half_is_scored_and_the_fit_uses_only_the_left():
    gt = _photo()
    pred = gt.clone()
    pred[:, 5:] += 0.1  # the left half matches (identity map); the right half is 0.1 too bright
    r = exposure_matched_psnr(pred, gt, ridge=0.0)
    # the identity fitted on the left leaves the right half's error of 0.1: PSNR 20 dB exactly
    assert r["psnr_matched"] == pytest.approx(20.0, abs=1e-5)
    assert r["psnr_right"] == pytest.approx(20.0, abs=1e-5)


def test_a_flat_left_half_gives_a_map_near_identity():
    gt = _photo()
    gt[:, :5] = 0.5  # a wall of one colour: any map through (0.5, 0.5, 0.5) fits it
    pred = gt.clone()
    r = exposure_matched_psnr(pred, gt)
    assert r["psnr_matched"] > 60  # the ridge picks the identity, which is right here


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="2 pixels wide"):
        exposure_matched_psnr(torch.zeros(4, 1, 3), torch.zeros(4, 1, 3))
    with pytest.raises(ValueError, match="equal shape"):
        exposure_matched_psnr(torch.zeros(4, 4, 3), torch.zeros(4, 5, 3))
