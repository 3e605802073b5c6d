"""Sparse depth samples (``frames[i].sparse_depth_path``) -> per-pixel depth and weight maps.

A photo capture's depth supervision is a few hundred to a few thousand points per image (the SfM
track points, written by ``hnerf process``; see ``heritage_nerf.capture.sparse_depth``). They are
stored as points, not as a map, so that any load-time downscale keeps every one of them: a point at
``(u, v)`` (pixels of the full-size image; pixel ``(i, j)`` spans ``[i, i + 1) x [j, j + 1)``)
lands in pixel ``(floor(u / N), floor(v / N))`` of the image downscaled ``N`` times. Points in the
rows / columns that the downscale crops are dropped.

Where several points fall into one pixel (more of them at larger ``N``) the one with the highest
weight is kept, and of equal weights the nearest: averaging depths across an occlusion edge would
give a depth that is on neither surface.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from heritage_nerf.data.images import NUMPY_READ_LOCK
from heritage_nerf.data.scene import SceneError

REQUIRED = ("uv", "depth")


def read_sparse_depth(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(uv [M, 2], depth [M], weight [M])`` float64 from a ``.npz`` with arrays ``uv``, ``depth``
    and optionally ``weight`` (default 1).

    ``depth`` is z-depth along the camera's −z axis in world units (``depth_scale`` does not
    apply). Samples with a non-finite value, a depth <= 0 or a weight <= 0 are dropped. Raises
    :class:`SceneError` naming the file when it is missing, unreadable or malformed.
    """
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"sparse depth file not found: {path} (re-run hnerf process, or remove "
                         "'sparse_depth_path' from the frame)")
    try:
        with NUMPY_READ_LOCK, np.load(path, allow_pickle=False) as z:
            missing = [k for k in REQUIRED if k not in z.files]
            if missing:
                raise SceneError(f"{path}: sparse depth needs arrays {', '.join(REQUIRED)}; "
                                 f"missing {', '.join(missing)}")
            uv = np.asarray(z["uv"], np.float64)
            depth = np.asarray(z["depth"], np.float64)
            weight = np.asarray(z["weight"], np.float64) if "weight" in z.files else np.ones_like(depth)
    except SceneError:
        raise
    except (OSError, ValueError, EOFError) as e:
        raise SceneError(f"cannot read sparse depth {path}: {e} (not an .npz file, or damaged)") from e
    m = depth.reshape(-1).shape[0]
    if uv.shape != (m, 2) or weight.reshape(-1).shape[0] != m:
        raise SceneError(f"{path}: expected uv [M, 2], depth [M], weight [M]; got uv {list(uv.shape)}, "
                         f"depth {list(depth.shape)}, weight {list(weight.shape)}")
    depth, weight = depth.reshape(-1), weight.reshape(-1)
    ok = np.isfinite(uv).all(1) & np.isfinite(depth) & np.isfinite(weight) & (depth > 0) & (weight > 0)
    return uv[ok], depth[ok], weight[ok]


def rasterize(uv: np.ndarray, depth: np.ndarray, weight: np.ndarray, downscale: int,
              shape: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """Splat samples into ``(depth [H, W], weight [H, W])`` float32 maps of the downscaled image.

    ``uv``: ``[M, 2]`` full-size pixels; ``shape``: ``(H, W)`` of the downscaled image (the full size
    divided by ``downscale``, rounded down). A sample goes to pixel ``floor(uv / downscale)``; one
    per pixel is kept (highest weight, then nearest). Pixels without a sample are 0 in both maps.
    """
    h, w = shape
    out_d, out_w = np.zeros(h * w, np.float32), np.zeros(h * w, np.float32)
    px = np.floor(np.asarray(uv, np.float64) / downscale).astype(np.int64).reshape(-1, 2)
    inside = (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
    pix = px[inside, 1] * w + px[inside, 0]
    d, wt = np.asarray(depth)[inside], np.asarray(weight)[inside]
    if len(pix):
        order = np.lexsort((d, -wt, pix))  # by pixel, then weight descending, then depth ascending
        first = np.unique(pix[order], return_index=True)[1]
        keep = order[first]
        out_d[pix[keep]], out_w[pix[keep]] = d[keep], wt[keep]
    return torch.from_numpy(out_d.reshape(h, w)), torch.from_numpy(out_w.reshape(h, w))


def sparse_depth_reader(path: Path, downscale: int, shape: tuple[int, int], uv_scale=(1.0, 1.0)):
    """A callable returning ``[2, H, W]`` (depth, weight) for :func:`images.load_map_batch`-style
    parallel loading; ``uv_scale`` rescales ``uv`` when the image file is not the json's ``w, h``."""
    def read() -> torch.Tensor:
        uv, d, wt = read_sparse_depth(path)
        uv = uv * np.asarray(uv_scale, np.float64)
        return torch.stack(rasterize(uv, d, wt, downscale, shape))

    return read
