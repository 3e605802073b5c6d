"""images.py: area filter, depth filter, compositing, error messages for bad files."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch
from PIL import Image, ImageFile

from heritage_nerf.data import SceneError
from heritage_nerf.data.images import (
    area_downscale,
    composite_downscale,
    depth_downscale,
    load_rgb_batch,
    read_depth,
    read_image,
    read_mask,
    read_rgb,
)


def test_area_downscale_4x4_to_2x2_by_hand():
    x = torch.arange(16, dtype=torch.float32).reshape(4, 4)
    # blocks: [0 1; 4 5] -> 2.5, [2 3; 6 7] -> 4.5, [8 9; 12 13] -> 10.5, [10 11; 14 15] -> 12.5
    expected = torch.tensor([[2.5, 4.5], [10.5, 12.5]])
    assert torch.equal(area_downscale(x, 2), expected)
    rgb = torch.stack([x, 2 * x, x + 1], dim=-1)
    assert torch.allclose(area_downscale(rgb, 2), torch.stack([expected, 2 * expected, expected + 1], -1))
    assert torch.equal(area_downscale(x, 1), x)
    assert torch.equal(area_downscale(x, 4), torch.tensor([[7.5]]))


def test_area_downscale_crops_remainder():
    x = torch.arange(35, dtype=torch.float32).reshape(5, 7)
    y = area_downscale(x, 2)
    assert y.shape == (2, 3)
    assert y[0, 0] == (0 + 1 + 7 + 8) / 4
    assert y[1, 2] == (18 + 19 + 25 + 26) / 4  # rows 2-3, cols 4-5; row 4 and col 6 cropped
    with pytest.raises(SceneError, match="smaller than the downscale"):
        area_downscale(x, 8)
    with pytest.raises(SceneError, match="positive integer"):
        area_downscale(x, 0)


def test_depth_downscale_averages_valid_pixels_only():
    d = torch.tensor([[1.0, 0.0, 0.0, 0.0], [3.0, 0.0, 0.0, 0.0], [2.0, 2.0, 5.0, float("nan")], [2.0, 2.0, 0.0, 7.0]])
    assert torch.equal(depth_downscale(d, 2), torch.tensor([[2.0, 0.0], [2.0, 6.0]]))


def test_alpha_is_composited_before_averaging():
    # one opaque red pixel and three fully transparent (garbage green) pixels, over white
    x = torch.zeros(2, 2, 4)
    x[..., 1] = 1.0
    x[0, 0] = torch.tensor([1.0, 0.0, 0.0, 1.0])
    rgb, a = composite_downscale(x, 2, background=(1.0, 1.0, 1.0))
    assert torch.allclose(rgb, torch.tensor([[[1.0, 0.75, 0.75]]]))  # (red + 3 white) / 4
    assert torch.allclose(a, torch.tensor([[0.25]]))
    straight, _ = composite_downscale(x, 2, background=None)
    assert torch.allclose(straight, torch.tensor([[[1.0, 0.0, 0.0]]]))  # premultiplied mean / alpha


def _jpeg_bytes(seed=0) -> bytes:
    rng = np.random.default_rng(seed)
    buf = io.BytesIO()
    Image.fromarray((rng.random((48, 64, 3)) * 255).astype(np.uint8)).save(buf, "JPEG", quality=90)
    return buf.getvalue()


def test_read_image_rgb_rgba_and_grey(tmp_path):
    arr = np.zeros((4, 6, 4), np.uint8)
    arr[..., 0] = 255
    arr[..., 3] = 51
    Image.fromarray(arr, "RGBA").save(tmp_path / "a.png")
    x = read_image(tmp_path / "a.png")
    assert x.shape == (4, 6, 4) and x.dtype == torch.float32
    assert torch.allclose(x[0, 0], torch.tensor([1.0, 0.0, 0.0, 0.2]))
    rgb, a = read_rgb(tmp_path / "a.png", 2, background=(1.0, 1.0, 1.0))
    assert rgb.shape == (2, 3, 3) and torch.allclose(rgb[0, 0], torch.tensor([1.0, 0.8, 0.8]))
    assert torch.allclose(a, torch.full((2, 3), 0.2))
    Image.fromarray(np.full((4, 6), 128, np.uint8), "L").save(tmp_path / "g.png")
    assert read_image(tmp_path / "g.png").shape == (4, 6, 3)
    assert torch.allclose(read_mask(tmp_path / "g.png", 2), torch.full((2, 3), 128 / 255))


def test_truncated_jpeg_raises_naming_the_file(tmp_path):
    data = _jpeg_bytes()
    bad = tmp_path / "cut.jpg"
    bad.write_bytes(data[: len(data) // 2])
    assert ImageFile.LOAD_TRUNCATED_IMAGES is False
    with pytest.raises(SceneError, match="cut.jpg.*truncated"):
        read_image(bad)
    (tmp_path / "ok.jpg").write_bytes(data)
    assert read_image(tmp_path / "ok.jpg").shape == (48, 64, 3)


@pytest.mark.shared_data
def test_truncated_real_jpeg_raises(tmp_path, shared_datasets):
    data = (shared_datasets / "instant_ngp_fox" / "fox" / "images" / "0001.jpg").read_bytes()
    bad = tmp_path / "0001.jpg"
    bad.write_bytes(data[: int(len(data) * 0.9)])
    with pytest.raises(SceneError, match=r"0001\.jpg"):
        read_image(bad)


def test_missing_and_corrupt_files(tmp_path):
    with pytest.raises(SceneError, match="not found.*nope.png"):
        read_image(tmp_path / "nope.png")
    (tmp_path / "junk.png").write_bytes(b"this is not a png at all")
    with pytest.raises(SceneError, match="junk.png"):
        read_image(tmp_path / "junk.png")
    with pytest.raises(SceneError, match="junk.png"):
        load_rgb_batch([tmp_path / "junk.png"])


def test_batch_loader_parallel_matches_single_and_checks_sizes(tmp_path):
    rng = np.random.default_rng(1)
    paths = []
    for i in range(5):
        p = tmp_path / f"{i}.png"
        Image.fromarray((rng.random((8, 12, 4)) * 255).astype(np.uint8), "RGBA").save(p)
        paths.append(p)
    imgs, alphas, full = load_rgb_batch(paths, 2, background=(1.0, 1.0, 1.0))
    assert imgs.shape == (5, 4, 6, 3) and alphas.shape == (5, 4, 6) and full == (8, 12)
    for i, p in enumerate(paths):
        rgb, a = read_rgb(p, 2, background=(1.0, 1.0, 1.0))
        assert torch.equal(imgs[i], rgb) and torch.equal(alphas[i], a)
    Image.fromarray(np.zeros((10, 12, 3), np.uint8)).save(tmp_path / "big.png")
    with pytest.raises(SceneError, match="big.png.*12x10"):
        load_rgb_batch(paths + [tmp_path / "big.png"])


def test_read_depth_png_millimetres_and_npy_metres(tmp_path):
    mm = np.array([[1000, 0], [2000, 3000]], np.uint16)
    Image.fromarray(mm).save(tmp_path / "d.png")
    assert torch.allclose(read_depth(tmp_path / "d.png"), torch.tensor([[1.0, 0.0], [2.0, 3.0]]))
    assert torch.allclose(read_depth(tmp_path / "d.png", 2, world_scale=0.5), torch.tensor([[1.0]]))
    np.save(tmp_path / "d.npy", np.array([[1.5, 0.0], [0.0, 0.5]], np.float32))
    assert torch.allclose(read_depth(tmp_path / "d.npy", 2), torch.tensor([[1.0]]))
    Image.fromarray(np.zeros((2, 2), np.uint8)).save(tmp_path / "vis.png")
    with pytest.raises(SceneError, match="8-bit"):
        read_depth(tmp_path / "vis.png")


def test_crop_note():
    from heritage_nerf.data.images import crop_note

    assert crop_note((1920, 1080), 16) == {"cropped_px": [0, 8]}
    assert crop_note((800, 800), 8) == {}
