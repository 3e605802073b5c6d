"""Render a camera path of a baked asset with the reference renderer and encode an H.264 MP4.

Encoding is PyAV's bundled FFmpeg (libx264, yuv420p), so no system ffmpeg is needed. The file is
written next to the target under a temporary name and renamed at the end: ``out_mp4`` is a
complete video or untouched.
"""

from __future__ import annotations

import os
import tempfile
from fractions import Fraction
from pathlib import Path

from heritage_nerf.render.camera_path import CameraPath, load_camera_path, parse_camera_path

DEFAULT_SIZE = 800


class VideoError(ValueError):
    """Options that cannot make a video (odd size, unwritable output); the message says why."""


def video_size(path: CameraPath, width: int | None = None, height: int | None = None) -> tuple[int, int]:
    """``(W, H)``: the arguments, else the path's ``width``/``height``, else 800 x 800; one side
    alone keeps the path's aspect (square without one). Both must be even (yuv420p)."""
    pw, ph = path.width, path.height
    aspect = (ph / pw) if pw and ph else 1.0
    if width and not height:
        height = round(width * aspect / 2) * 2 if not ph or width != pw else ph
    elif height and not width:
        width = round(height / aspect / 2) * 2 if not pw or height != ph else pw
    w, h = int(width or pw or DEFAULT_SIZE), int(height or ph or DEFAULT_SIZE)
    if w <= 0 or h <= 0:
        raise VideoError(f"video size {w}x{h}: width and height must be positive")
    if w % 2 or h % 2:
        raise VideoError(f"video size {w}x{h}: H.264 (yuv420p) needs an even width and height")
    return w, h


def _as_path(path_json) -> CameraPath:
    if isinstance(path_json, CameraPath):
        return path_json
    if isinstance(path_json, dict):
        return parse_camera_path(path_json)
    return load_camera_path(path_json)


SPREAD_BYTES = 256 << 20
"""Rendered frames a video may hold before encoding them (see :func:`render_path_video`)."""


def spread_order(n: int) -> list[int]:
    """The frames ``0 .. n-1`` in an order whose every prefix is spread evenly along the path
    (the van der Corput sequence, base 2): 8 -> 0 4 2 6 1 5 3 7."""
    order, seen, k = [], set(), 0
    while len(order) < n:
        x, f, j = 0.0, 0.5, k
        while j:
            x += f * (j & 1)
            j >>= 1
            f /= 2
        i = int(x * n)
        if i not in seen:
            seen.add(i)
            order.append(i)
        k += 1
    return order


def render_path_video(asset_dir, path_json, out_mp4, width: int | None = None, height: int | None = None,
                      progress=None, *, device="cpu", crf: int = 18, asset=None) -> dict:
    """Render every frame of a camera path and write them as an MP4.

    Args:
        asset_dir: baked asset directory (ignored when ``asset`` is given).
        path_json: camera-path file, parsed JSON dict or :class:`CameraPath`.
        out_mp4: output file (its directory is created).
        width, height: video size (see :func:`video_size`).
        progress: ``progress(done, total)`` after each frame, or None.
        device: where the reference renderer runs (``cpu``, ``cuda``).
        crf: x264 constant rate factor (18: visually lossless).
        asset: an already loaded :class:`~heritage_nerf.render.Asset`.
    Returns: ``{"path", "frames", "width", "height", "fps", "bytes"}``.
    """
    import av
    import numpy as np

    from heritage_nerf.files import to_uint8
    from heritage_nerf.render.asset import load_asset
    from heritage_nerf.render.reference import render_asset

    path = _as_path(path_json)
    w, h = video_size(path, width, height)
    cams = path.cameras(w, h)
    if asset is None:
        asset = load_asset(asset_dir, device)
    out = Path(out_mp4)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp.mp4", dir=out.parent)
    except OSError as e:
        raise VideoError(f"cannot write {out}: {e.strerror}") from None
    os.close(fd)
    rate = Fraction(path.fps).limit_denominator(1001)
    try:
        with av.open(tmp, "w", format="mp4") as container:
            stream = container.add_stream("libx264", rate=rate)
            stream.width, stream.height = w, h
            stream.pix_fmt = "yuv420p"
            stream.options = {"crf": str(int(crf)), "preset": "medium"}
            stream.codec_context.time_base = 1 / rate
            def encode(i: int, rgb) -> None:
                frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
                frame.pts = i
                frame.time_base = stream.codec_context.time_base
                for packet in stream.encode(frame):
                    container.mux(packet)

            # A frame's cost varies tenfold along a path (an orbit of a capture taken from one
            # side passes behind its shell); frames rendered spread along the path first make
            # the progress, and the ETA read from it, true from the first few. They are held
            # until encoded in order, so only where they fit in SPREAD_BYTES.
            spread = len(cams) * w * h * 3 <= SPREAD_BYTES
            held: dict[int, object] = {}
            nxt = 0
            for k, i in enumerate(spread_order(len(cams)) if spread else range(len(cams))):
                held[i] = to_uint8(render_asset(asset, cams[i])["rgb"].clamp(0, 1))
                while nxt in held:
                    encode(nxt, held.pop(nxt))
                    nxt += 1
                if progress is not None:
                    progress(k + 1, len(cams))
            for packet in stream.encode(None):
                container.mux(packet)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, out)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return {"path": out, "frames": len(cams), "width": w, "height": h, "fps": path.fps,
            "bytes": out.stat().st_size}


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m
