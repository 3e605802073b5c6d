"""Image, mask and depth files -> float32 tensors, area-downscaled at load time.

Every reader raises :class:`SceneError` naming the file when it is missing, unreadable, corrupt or
truncated (``PIL.ImageFile.LOAD_TRUNCATED_IMAGES`` is never switched on, so a cut-off JPEG fails
instead of loading half grey).

Downscaling by an integer factor ``N`` is a box (area) filter: output pixel ``(u', v')`` is the mean
of the ``N x N`` input block ``[N u', N u' + N) x [N v', N v' + N)``. Its centre is therefore at
``N (u' + 0.5)`` in input pixels, so intrinsics scale exactly as ``f / N``, ``c / N``. When ``H`` or
``W`` is not a multiple of ``N`` the last ``H mod N`` rows / ``W mod N`` columns are cropped (the
principal point is unaffected because the crop is at the bottom / right edge).

Colour with alpha is composited over the background *before* averaging (equivalently: premultiplied
averaging), which is what a camera with an ``N``-times coarser sensor would see.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from PIL import Image, ImageFile

from heritage_nerf.data.scene import SceneError

# numpy parses every .npy header with ``ast.literal_eval``; CPython 3.11 keeps the AST builder's
# recursion counter in interpreter-wide state, so two loader threads parsing at once can fail with
# "SystemError: AST constructor recursion depth mismatch" (seen in CI). Every .npy/.npz read on the
# loader's thread pool holds this lock; the reads are small, the decode work stays parallel.
NUMPY_READ_LOCK = threading.Lock()

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".JPG", ".JPEG", ".PNG", ".tif", ".tiff", ".bmp", ".webp")


def _open(path: Path) -> Image.Image:
    """Open and fully decode ``path`` or raise a :class:`SceneError` naming it."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"image file not found: {path}")
    # Belt and braces: a truncated file must raise, never load partially.
    ImageFile.LOAD_TRUNCATED_IMAGES = False
    img = None
    try:
        img = Image.open(path)
        img.load()  # Pillow closes the file itself once a single-frame image is loaded
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as e:
        if img is not None:
            img.close()
        raise SceneError(f"cannot read image {path}: {e} (file is corrupt, truncated or not an image)") from e
    return img


def image_size(path: Path) -> tuple[int, int]:
    """``(H, W)`` of an image file from its header (no decoding)."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"image file not found: {path}")
    try:
        with Image.open(path) as img:
            w, h = img.size
    except (OSError, ValueError, SyntaxError) as e:
        raise SceneError(f"cannot read image {path}: {e}") from e
    return h, w


def has_alpha(path: Path) -> bool:
    """Whether the image file carries an alpha channel (header only)."""
    try:
        with Image.open(path) as img:
            return img.mode in ("RGBA", "LA", "PA", "RGBa", "La") or "transparency" in img.info
    except (OSError, ValueError, SyntaxError) as e:
        raise SceneError(f"cannot read image {path}: {e}") from e


def area_downscale(x: torch.Tensor, factor: int) -> torch.Tensor:
    """Box-filter ``x`` (``[H, W]`` or ``[H, W, C]``) by an integer ``factor``.

    ``out[i, j] = mean(x[f i : f i + f, f j : f j + f])``; a remainder of ``H mod f`` rows and
    ``W mod f`` columns is cropped. Returns float32 ``[H // f, W // f(, C)]``.
    """
    if factor < 1 or int(factor) != factor:
        raise SceneError(f"downscale factor must be a positive integer, got {factor}")
    factor = int(factor)
    x = x.float() if x.dtype != torch.float32 else x
    if factor == 1:
        return x
    h, w = x.shape[0] // factor, x.shape[1] // factor
    if h == 0 or w == 0:
        raise SceneError(f"image of size {tuple(x.shape[:2])} is smaller than the downscale factor {factor}")
    x = x[: h * factor, : w * factor]
    tail = x.shape[2:]
    return x.reshape(h, factor, w, factor, *tail).mean(dim=(1, 3))


def crop_note(size: tuple[int, int], factor: int) -> dict:
    """``{"cropped_px": [H mod f, W mod f]}`` when downscaling ``size = (H, W)`` crops, else ``{}``."""
    rem = [int(size[0]) % factor, int(size[1]) % factor]
    return {"cropped_px": rem} if any(rem) else {}


def depth_downscale(d: torch.Tensor, factor: int) -> torch.Tensor:
    """Downscale a ``[H, W]`` depth map, averaging only valid (non-zero, finite) pixels.

    A block with no valid pixel gives 0 (invalid).
    """
    d = d.float()
    d = torch.where(torch.isfinite(d) & (d > 0), d, torch.zeros(()))
    if factor == 1:
        return d
    valid = (d > 0).float()
    s = area_downscale(d, factor)
    n = area_downscale(valid, factor)
    return torch.where(n > 0, s / n.clamp_min(1e-12), torch.zeros(()))


def _to_float(img: Image.Image, path: Path) -> np.ndarray:
    """Decoded colour image -> float32 ``[H, W, 3 or 4]`` in [0, 1] (16-bit grey scaled by 1/65535)."""
    mode = img.mode
    if mode.startswith("I") or mode == "F":
        a = np.asarray(img, dtype=np.float32)
        a = a if mode == "F" else a / 65535.0
        return np.repeat(a[..., None], 3, axis=2)
    if mode not in ("RGB", "RGBA"):
        alpha = mode in ("LA", "PA", "La", "RGBa") or "transparency" in img.info
        img = img.convert("RGBA" if alpha else "RGB")
    a = np.asarray(img)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise SceneError(f"image {path} has unsupported layout {a.shape} (mode {mode})")
    return a.astype(np.float32) / 255.0


def decode(path: Path) -> torch.Tensor:
    """Decode a colour image file to float32 ``[H, W, 3]`` RGB or ``[H, W, 4]`` straight RGBA in [0, 1]."""
    path = Path(path)
    return torch.from_numpy(_to_float(_open(path), path))


def composite_downscale(
    x: torch.Tensor, downscale: int = 1, background: Sequence[float] | None = None
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """``[H, W, 3|4]`` decoded image -> ``(rgb [h, w, 3], alpha [h, w] or None)``.

    With alpha and a background: ``rgb = area(c * a + bg * (1 - a))``; with alpha and
    ``background=None``: ``rgb = area(c * a) / area(a)`` (straight colour, 0 where fully
    transparent). ``alpha = area(a)``. Without alpha: ``rgb = area(c)``.
    """
    if x.shape[2] == 3:
        return area_downscale(x, downscale), None
    c, a = x[..., :3], x[..., 3:]
    if background is not None:
        bg = torch.as_tensor(background, dtype=torch.float32)
        rgb = area_downscale(c * a + bg * (1.0 - a), downscale)
        return rgb, area_downscale(a[..., 0], downscale)
    pa = area_downscale(c * a, downscale)
    aa = area_downscale(a, downscale)
    rgb = torch.where(aa > 0, pa / aa.clamp_min(1e-12), torch.zeros(()))
    return rgb, aa[..., 0]


def read_image(path: Path, downscale: int = 1) -> torch.Tensor:
    """Read a colour image as float32 ``[h, w, 3]`` (RGB) or ``[h, w, 4]`` (straight RGBA) in [0, 1].

    The downscale averages straight RGBA channel by channel; use :func:`read_rgb` to composite
    alpha correctly before averaging.
    """
    return area_downscale(decode(path), downscale)


def read_rgb(
    path: Path, downscale: int = 1, background: Sequence[float] | None = None
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Read a colour image composited over ``background`` and downscaled (see :func:`composite_downscale`)."""
    return composite_downscale(decode(path), downscale, background)


def read_mask(path: Path, downscale: int = 1) -> torch.Tensor:
    """Read a mask image (any mode; uses alpha if present, else luminance) as ``[h, w]`` in [0, 1]."""
    path = Path(path)
    img = _open(path)
    if img.mode in ("RGBA", "LA", "PA"):
        img = img.getchannel("A")
    elif img.mode == "1":
        img = img.convert("L")
    if img.mode in ("I;16", "I;16B", "I;16L"):
        m = np.asarray(img, dtype=np.float32) / 65535.0
    elif img.mode in ("I", "F"):
        m = np.asarray(img, dtype=np.float32)
        m = m / m.max() if m.max() > 1.0 else m
    else:
        m = np.asarray(img.convert("L"), dtype=np.float32) / 255.0
    return area_downscale(torch.from_numpy(np.ascontiguousarray(m)), downscale)


def read_depth(path: Path, downscale: int = 1, png_scale: float = 1e-3, world_scale: float = 1.0) -> torch.Tensor:
    """Read a depth map as float32 ``[h, w]`` in world units (0 = invalid).

    - integer PNG / TIFF (uint16): ``value * png_scale`` metres (default millimetres);
    - ``.npy``: float metres, ``[H, W]`` or ``[H, W, 1]``.

    The metric depth is multiplied by ``world_scale`` (world units per metre) and downscaled with
    :func:`depth_downscale` (invalid pixels are not averaged in).
    """
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"depth file not found: {path}")
    if path.suffix.lower() == ".npy":
        try:
            with NUMPY_READ_LOCK:
                d = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as e:
            raise SceneError(f"cannot read depth {path}: {e}") from e
        d = np.squeeze(d)
        if d.ndim != 2:
            raise SceneError(f"depth {path} must be [H, W], got shape {d.shape}")
        d = d.astype(np.float32)
    else:
        img = _open(path)
        if img.mode in ("RGB", "RGBA", "P", "L", "LA"):
            raise SceneError(
                f"depth {path} is an 8-bit {img.mode} image, not metric depth: "
                "write uint16 PNG (millimetres) or .npy float metres"
            )
        # float images ("F": 32-bit TIFF) are metres already; integer ones are scaled by png_scale
        d = np.asarray(img, dtype=np.float32) * (1.0 if img.mode == "F" else float(png_scale))
    return depth_downscale(torch.from_numpy(np.ascontiguousarray(d)) * float(world_scale), downscale)


def _workers(n: int) -> int:
    return max(1, min(n, 8, (os.cpu_count() or 1) * 2))


def load_rgb_batch(
    paths: Sequence[Path], downscale: int = 1, background: Sequence[float] | None = None
) -> tuple[torch.Tensor, torch.Tensor | None, tuple[int, int]]:
    """Load many colour images in parallel into one preallocated tensor.

    Returns ``(images [N, h, w, 3], alphas [N, h, w] or None, (H, W) full-resolution size)``.
    Alpha is returned when any image has it (images without alpha get 1). All images must share one
    size. Each worker decodes and downscales one image at a time, so peak memory is the output plus
    one full-resolution image per worker.
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise SceneError("no images to load")
    full = image_size(paths[0])
    h, w = full[0] // downscale, full[1] // downscale
    if h == 0 or w == 0:
        raise SceneError(f"{paths[0]} ({full[1]}x{full[0]}) is smaller than downscale {downscale}")
    out = torch.empty((len(paths), h, w, 3), dtype=torch.float32)
    alphas: torch.Tensor | None = None
    if any(has_alpha(p) for p in paths):
        alphas = torch.ones((len(paths), h, w), dtype=torch.float32)

    def one(i: int) -> None:
        x = decode(paths[i])
        if tuple(x.shape[:2]) != full:
            raise SceneError(
                f"image {paths[i]} is {x.shape[1]}x{x.shape[0]}, expected {full[1]}x{full[0]} like {paths[0]}"
            )
        rgb, a = composite_downscale(x, downscale, background)
        del x
        out[i] = rgb
        if a is not None and alphas is not None:
            alphas[i] = a

    _parallel(one, len(paths))
    return out, alphas, full


def load_map_batch(readers: Sequence, shape: tuple[int, int], labels: Sequence[str] | None = None) -> torch.Tensor:
    """Run ``readers[i]() -> [h, w]`` in parallel into one ``[N, h, w]`` tensor (masks, depths).

    ``labels[i]`` (the file name) is used in the error raised when a map's size differs from
    ``shape`` (its image's downscaled size).
    """
    out = torch.zeros((len(readers), *shape), dtype=torch.float32)

    def one(i: int) -> None:
        m = readers[i]()
        if tuple(m.shape) != tuple(shape):
            what = labels[i] if labels else f"map {i}"
            raise SceneError(
                f"{what} is {tuple(m.shape)} after downscale but its image is {tuple(shape)}: "
                "masks and depth maps must have their image's size"
            )
        out[i] = m

    _parallel(one, len(readers))
    return out


def _parallel(fn, n: int) -> None:
    """``fn(i)`` for ``i < n`` on a thread pool; the first error is re-raised."""
    if n == 1:
        fn(0)
        return
    pool = ThreadPoolExecutor(max_workers=_workers(n))
    try:
        for f in [pool.submit(fn, i) for i in range(n)]:
            f.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)  # on error: skip the images not started yet


def find_image(stem: Path) -> Path | None:
    """``stem`` itself if it is a file, else ``stem`` + the first image suffix that exists."""
    stem = Path(stem)
    if stem.is_file():
        return stem
    for s in IMAGE_SUFFIXES:
        p = stem.with_name(stem.name + s)
        if p.is_file():
            return p
    return None
