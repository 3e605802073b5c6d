"""Photo loading: EXIF orientation, downscaling, focal-length priors, and a list of what was skipped.

Every regular, non-hidden file of the folder is tried with Pillow; whatever cannot be decoded
completely (not an image, a truncated JPEG, ...) is listed in ``skipped`` with the reason instead of
failing the whole capture. HEIC/HEIF is read when the optional ``pillow-heif`` package is installed.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from PIL import Image, ImageOps, UnidentifiedImageError

_EXIF_IFD = 0x8769
_MAKE, _MODEL = 0x010F, 0x0110
_FOCAL_MM, _FOCAL_35MM = 0x920A, 0xA405
_FPLANE_XRES, _FPLANE_UNIT = 0xA20E, 0xA210
_UNIT_MM = {2: 25.4, 3: 10.0, 4: 1.0, 5: 0.001}  # EXIF FocalPlaneResolutionUnit -> millimetres
_DIAG_35MM = math.hypot(36.0, 24.0)

try:  # optional: iPhone photos
    import pillow_heif  # type: ignore

    pillow_heif.register_heif_opener()
except ImportError:  # pragma: no cover - depends on the environment
    pass


@dataclass
class LoadedImage:
    """One usable photo, upright and at its written size.

    Attributes:
        name: file name it will have in ``SCENE_DIR/images`` (``"IMG_0001.png"``).
        image: RGB Pillow image, EXIF orientation applied, longest side <= ``max_size``.
        source: the file it came from.
        focal_px: focal-length prior in pixels of ``image`` from EXIF, or ``None``.
        device: key grouping images of one device: ``(make, model, width, height)``.
        scale: written size / original size.
    """

    name: str
    image: Image.Image
    source: Path
    focal_px: float | None
    device: tuple
    scale: float


def list_files(folder: Path) -> list[Path]:
    """Regular, non-hidden files of ``folder`` in natural order (``img2`` before ``img10``)."""
    files = [p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")]
    return sorted(files, key=lambda p: [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p.name)])


def resize_to_max(image: Image.Image, max_size: int) -> tuple[Image.Image, float]:
    """Downscale so the longest side is at most ``max_size`` (never upscale). Returns (image, scale)."""
    w, h = image.size
    longest = max(w, h)
    if longest <= max_size:
        return image, 1.0
    s = max_size / longest
    size = (max(1, round(w * s)), max(1, round(h * s)))
    return image.resize(size, Image.Resampling.LANCZOS), size[0] / w


def to_rgb(image: Image.Image) -> Image.Image:
    """RGB copy; alpha is composited over white, 16-bit and palette images are converted."""
    if image.mode == "RGB":
        return image
    if image.mode in ("RGBA", "LA") or (image.mode == "P" and "transparency" in image.info):
        rgba = image.convert("RGBA")
        background = Image.new("RGBA", rgba.size, (255, 255, 255, 255))
        return Image.alpha_composite(background, rgba).convert("RGB")
    if image.mode.startswith("I;16") or image.mode == "I":
        return image.point(lambda v: v / 256).convert("L").convert("RGB")
    return image.convert("RGB")


def exif_focal_px(image: Image.Image, width: int, height: int, scale: float) -> float | None:
    """Focal length in pixels of the upright, resized image (``width`` x ``height``) from EXIF.

    Uses the 35 mm-equivalent focal length (defined on the diagonal: f_px = f35 / 43.27 mm * diag_px)
    when present, else FocalLength with FocalPlaneXResolution. ``None`` when EXIF has neither.
    """
    try:
        exif = image.getexif()
        sub = exif.get_ifd(_EXIF_IFD)
    except Exception:  # noqa: BLE001 - broken EXIF is no reason to drop the photo
        return None
    f35 = _as_float(sub.get(_FOCAL_35MM))
    if f35 and f35 > 0:
        return f35 / _DIAG_35MM * math.hypot(width, height)
    f_mm, xres, unit = _as_float(sub.get(_FOCAL_MM)), _as_float(sub.get(_FPLANE_XRES)), sub.get(_FPLANE_UNIT)
    if f_mm and xres and unit in _UNIT_MM:
        # FocalPlaneXResolution is pixels per unit along the sensor's (unrotated) width; rotation by
        # EXIF orientation does not change the focal length in pixels, resizing does.
        return f_mm * xres / _UNIT_MM[unit] * scale
    return None


_GPS_IFD = 0x8825


def exif_gps(path: Path) -> tuple[float, float, float | None] | None:
    """``(latitude, longitude, altitude or None)`` in degrees / metres from a photo's EXIF GPS
    block, or ``None`` when it has none (or it is unreadable). Only the header is read."""
    try:
        with Image.open(path) as im:
            gps = im.getexif().get_ifd(_GPS_IFD)
    except Exception:  # noqa: BLE001 - no usable GPS is not an error
        return None
    if not gps or 2 not in gps or 4 not in gps:
        return None

    def degrees(dms, ref, negative):
        try:
            d, m, sec = (float(x) for x in dms)
        except (TypeError, ValueError, ZeroDivisionError):
            return None
        v = d + m / 60 + sec / 3600
        return -v if str(ref).strip("\x00 ").upper() == negative else v
    lat, lon = degrees(gps[2], gps.get(1, "N"), "S"), degrees(gps[4], gps.get(3, "E"), "W")
    if lat is None or lon is None or not (-90 <= lat <= 90 and -180 <= lon <= 180) or (lat == 0 and lon == 0):
        return None
    alt = _as_float(gps.get(6))
    if alt is not None and gps.get(5) in (1, b"\x01"):
        alt = -alt
    return lat, lon, alt


def _as_float(v) -> float | None:
    try:
        return float(v) if v is not None else None
    except (TypeError, ValueError, ZeroDivisionError):
        return None


def _device_key(image: Image.Image, size: tuple[int, int]) -> tuple:
    try:
        exif = image.getexif()
        make, model = str(exif.get(_MAKE, "")).strip("\x00 "), str(exif.get(_MODEL, "")).strip("\x00 ")
    except Exception:  # noqa: BLE001
        make = model = ""
    return (make, model, size[0], size[1])


def load_image(path: Path, max_size: int) -> tuple[Image.Image, float, float | None, tuple]:
    """Decode ``path`` fully, apply EXIF orientation, convert to RGB and downscale.

    Returns ``(image, scale, focal_px, device_key)``. Raises ``OSError``/``ValueError`` for a file
    that is not an image or is truncated.
    """
    with Image.open(path) as raw:
        raw.load()  # a truncated JPEG fails here ("image file is truncated")
        upright = ImageOps.exif_transpose(raw)
        rgb = to_rgb(upright)
        image, scale = resize_to_max(rgb, max_size)
        focal = exif_focal_px(raw, image.width, image.height, scale)
        device = _device_key(raw, image.size)
        if image is raw:
            image = image.copy()
    return image, scale, focal, device


def unique_name(stem: str, taken: set[str], ext: str = ".png") -> str:
    """``stem + ext`` with characters outside [A-Za-z0-9._-] replaced, made unique within ``taken``."""
    base = re.sub(r"[^A-Za-z0-9._-]", "_", stem) or "image"
    name, k = base + ext, 1
    while name in taken:
        name, k = f"{base}_{k}{ext}", k + 1
    taken.add(name)
    return name


def load_folder(folder: Path, max_size: int, progress=None) -> tuple[list[LoadedImage], list[dict]]:
    """Every usable photo of ``folder`` and the files skipped (``[{"file", "reason"}]``)."""
    files = list_files(folder)
    loaded: list[LoadedImage] = []
    skipped: list[dict] = []
    taken: set[str] = set()
    for i, path in enumerate(files):
        try:
            image, scale, focal, device = load_image(path, max_size)
        except UnidentifiedImageError:
            skipped.append({"file": path.name, "reason": "not an image Pillow can read"})
        except (OSError, ValueError, SyntaxError) as e:  # truncated or corrupt data
            skipped.append({"file": path.name, "reason": f"unreadable: {e}"})
        else:
            name = unique_name(path.stem, taken)
            loaded.append(LoadedImage(name, image, path, focal, device, scale))
        if progress:
            progress("images", i + 1, len(files))
    return loaded, skipped
