"""Photo loading: EXIF orientation and focal prior, downscaling, skipped files."""

from __future__ import annotations

import math

import pytest
from PIL import Image

from heritage_nerf.capture.images import exif_focal_px, load_folder, load_image, resize_to_max, to_rgb, unique_name

from capture_helpers import texture


def _jpeg_with_exif(path, size=(80, 40), orientation=1, f35=None):
    exif = Image.Exif()
    exif[0x0112] = orientation
    exif[0x010F], exif[0x0110] = "Acme", "Cam 1"
    if f35:
        exif.get_ifd(0x8769)[0xA405] = f35
    texture(*size).save(path, exif=exif.tobytes(), quality=95)
    return path


def test_exif_orientation_applied(tmp_path):
    p = _jpeg_with_exif(tmp_path / "rot.jpg", size=(80, 40), orientation=6)  # 6 = rotate 90 clockwise
    image, scale, _, device = load_image(p, 1600)
    assert image.size == (40, 80) and scale == 1.0
    assert device == ("Acme", "Cam 1", 40, 80)


def test_exif_35mm_focal_prior(tmp_path):
    p = _jpeg_with_exif(tmp_path / "f.jpg", size=(300, 200), f35=35)
    image, scale, focal, _ = load_image(p, 150)
    assert image.size == (150, 100) and scale == pytest.approx(0.5)
    # f_px = f35 / 43.27 mm * diagonal of the written image
    assert focal == pytest.approx(35 / math.hypot(36, 24) * math.hypot(150, 100))


def test_no_exif_no_focal():
    im = texture(20, 10)
    assert exif_focal_px(im, 20, 10, 1.0) is None


def test_resize_to_max_never_upscales():
    im = Image.new("RGB", (1000, 500))
    small, s = resize_to_max(im, 400)
    assert small.size == (400, 200) and s == pytest.approx(0.4)
    same, s1 = resize_to_max(im, 2000)
    assert same is im and s1 == 1.0


def test_to_rgb_composites_alpha_over_white():
    rgba = Image.new("RGBA", (2, 2), (0, 0, 0, 0))
    assert to_rgb(rgba).getpixel((0, 0)) == (255, 255, 255)
    assert to_rgb(Image.new("L", (2, 2), 7)).getpixel((1, 1)) == (7, 7, 7)


def test_unique_name():
    taken = set()
    assert unique_name("IMG 1", taken) == "IMG_1.png"
    assert unique_name("IMG 1", taken) == "IMG_1_1.png"
    assert unique_name("", taken) == "image.png"


def test_folder_lists_and_skips_unreadable(tmp_path):
    for i in range(3):
        texture(32, 24, seed=i).save(tmp_path / f"ok{i}.png")
    good = tmp_path / "ok0.png"
    data = (tmp_path / "full.jpg")
    texture(64, 48).save(data, quality=95)
    (tmp_path / "cut.jpg").write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    data.unlink()
    (tmp_path / "notes.txt").write_text("not an image")
    (tmp_path / ".DS_Store").write_bytes(b"\0\1")
    loaded, skipped = load_folder(tmp_path, 1600)
    assert [im.name for im in loaded] == ["ok0.png", "ok1.png", "ok2.png"]
    assert loaded[0].source == good
    reasons = {s["file"]: s["reason"] for s in skipped}
    assert set(reasons) == {"cut.jpg", "notes.txt"}
    assert "truncated" in reasons["cut.jpg"]
    assert "not an image" in reasons["notes.txt"]
