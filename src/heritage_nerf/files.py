"""The few helpers that turn arrays into file bytes and put bytes on disk atomically.

Every file the library writes goes through :func:`write_atomic` (temp file in the target
directory, fsync, ``os.replace``): an interrupted write never leaves a half-written file, and
readers never see one.
"""

from __future__ import annotations

import io
import os
import tempfile
from pathlib import Path

import numpy as np


def write_atomic(path: str | os.PathLike, data: bytes | None = None, write=None) -> Path:
    """Write ``data`` (or call ``write(fileobj)``) to ``path`` atomically; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            if write is not None:
                write(f)
            else:
                f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def png_bytes(image: np.ndarray) -> bytes:
    """Encode ``[H, W]`` / ``[H, W, 3|4]`` uint8 or ``[H, W]`` uint16 as PNG bytes (lossless)."""
    from PIL import Image

    arr = np.ascontiguousarray(image)
    img = Image.fromarray(arr if arr.dtype == np.uint16 else arr.astype(np.uint8))
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=False, compress_level=6)
    return buf.getvalue()


def to_uint8(image) -> np.ndarray:
    """Float image in [0, 1] (tensor or array) -> uint8 array, rounded."""
    arr = image.detach().cpu().numpy() if hasattr(image, "detach") else np.asarray(image)
    return np.clip(np.round(arr * 255.0), 0, 255).astype(np.uint8)
