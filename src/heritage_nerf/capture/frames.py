"""Video -> the N sharpest, evenly spread frames, decoded with PyAV (no system ffmpeg).

The video is decoded twice: a first pass scores every frame's sharpness on a small grey copy, a
second pass keeps the chosen frames at full size. Decoding runs to the end of the stream and flushes
the decoder, so the last frame is scored like any other (the ``ffmpeg -ss <last time>`` trap of
reference §3 does not apply).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from heritage_nerf.capture.images import resize_to_max
from heritage_nerf.capture.options import CaptureError

SCORE_SIZE = 480  # longest side of the grey copy that sharpness is measured on


def laplacian_variance(gray: np.ndarray) -> float:
    """Variance of the 4-neighbour Laplacian ``L = g[y-1,x] + g[y+1,x] + g[y,x-1] + g[y,x+1] - 4 g[y,x]``.

    ``gray``: ``[H, W]`` intensities (any scale). Computed on interior pixels; higher is sharper.
    A constant image gives 0; blurring lowers it.
    """
    g = np.asarray(gray, dtype=np.float64)
    if g.ndim != 2 or min(g.shape) < 3:
        return 0.0
    lap = g[:-2, 1:-1] + g[2:, 1:-1] + g[1:-1, :-2] + g[1:-1, 2:] - 4.0 * g[1:-1, 1:-1]
    return float(lap.var())


def select_frames(scores: list[float] | np.ndarray, n: int) -> list[int]:
    """Indices of ``n`` frames spread evenly over ``len(scores)`` frames, sharpest of each window.

    Targets are ``t_i = i (m-1)/(n-1)``, so the first target is frame 0 and the last is frame
    ``m-1``. Each frame belongs to the window of its nearest target; the sharpest frame of each window
    is chosen, ties going to the frame nearest the target. With equal scores the result is the
    targets themselves, the last frame included. ``n >= m`` keeps every frame.

    Example: ``m=10, n=4`` gives targets 0, 3, 6, 9 and windows [0,1], [2,4], [5,7], [8,9].
    """
    s = np.asarray(scores, dtype=np.float64)
    m = len(s)
    if n <= 0 or m == 0:
        return []
    if n >= m:
        return list(range(m))
    if n == 1:
        return [int(np.argmax(s))]
    targets = np.arange(n) * (m - 1) / (n - 1)
    # window i = [lo_i, hi_i): cut between targets at the midpoint (frames on it go to the left window)
    cuts = np.floor((targets[:-1] + targets[1:]) / 2).astype(int) + 1
    lo = np.concatenate([[0], cuts])
    hi = np.concatenate([cuts, [m]])
    chosen = []
    for t, a, b in zip(targets, lo, hi):
        j = max(range(a, b), key=lambda k: (s[k], -abs(k - t), -k))
        chosen.append(int(j))
    return chosen


@dataclass
class VideoFrames:
    """The frames kept from a video.

    Attributes:
        images: RGB images, upright (display rotation applied), longest side <= max_size.
        indices: frame number of each image in the video (0-based, decode order).
        sharpness: Laplacian variance of each kept frame.
        num_frames: how many frames the video has (counted by decoding, not from metadata).
        fps: average frame rate from the container (0 if unknown).
    """

    images: list[Image.Image]
    indices: list[int]
    sharpness: list[float]
    num_frames: int
    fps: float


def _open(path: Path):
    import av

    try:
        container = av.open(str(path))
    except (av.FFmpegError, OSError, ValueError) as e:
        raise CaptureError(
            f"cannot decode video {path.name}: {e}",
            ["Check that the file plays in a media player; re-export it as H.264 MP4 if not."],
        ) from e
    if not container.streams.video:
        container.close()
        raise CaptureError(f"{path.name} has no video stream", ["Pass a video file (MP4, MOV, ...)."])
    stream = container.streams.video[0]
    stream.thread_type = "AUTO"
    return container, stream


def _frames(path: Path):
    """Yield every decodable frame of the first video stream; skips packets that fail to decode."""
    import av

    container, stream = _open(path)
    try:
        for packet in container.demux(stream):
            try:
                decoded = packet.decode()  # the final empty packet flushes the decoder
            except av.error.InvalidDataError:
                continue
            yield from decoded
    except av.FFmpegError as e:
        raise CaptureError(
            f"cannot decode video {path.name}: {e}",
            ["Check that the file plays in a media player; re-export it as H.264 MP4 if not."],
        ) from e
    finally:
        container.close()


def _upright(image: Image.Image, rotation: int) -> Image.Image:
    """Apply a display rotation of ``rotation`` degrees counter-clockwise (PyAV's ``frame.rotation``)."""
    r = int(round(rotation / 90.0)) % 4
    ops = {1: Image.Transpose.ROTATE_90, 2: Image.Transpose.ROTATE_180, 3: Image.Transpose.ROTATE_270}
    return image.transpose(ops[r]) if r else image


def _rotation(frame) -> int:
    try:
        return int(frame.rotation or 0)
    except (AttributeError, TypeError, ValueError):
        return 0


def score_video(path: Path, progress=None) -> tuple[list[float], float]:
    """Sharpness of every frame (decode order) and the average frame rate."""
    container, stream = _open(path)
    estimate = int(stream.frames or 0)
    if not estimate and stream.duration and stream.average_rate:
        estimate = int(float(stream.duration * stream.time_base) * float(stream.average_rate))
    fps = float(stream.average_rate or 0)
    container.close()
    scores: list[float] = []
    for frame in _frames(path):
        w, h = frame.width, frame.height
        s = min(1.0, SCORE_SIZE / max(w, h))
        small = frame.reformat(width=max(8, round(w * s)), height=max(8, round(h * s)), format="gray")
        scores.append(laplacian_variance(small.to_ndarray()))
        if progress:
            progress("frames", len(scores), max(estimate, len(scores)))
    return scores, fps


def extract_frames(path: Path, n: int, max_size: int, progress=None, sink=None) -> VideoFrames:
    """Decode ``path`` and keep ``n`` frames chosen by :func:`select_frames`.

    ``sink(index, image)``, when given, receives each kept frame instead of it being held in memory
    (``VideoFrames.images`` is then empty).
    """
    scores, fps = score_video(path, progress=progress)
    if not scores:
        raise CaptureError(
            f"no frame of {path.name} could be decoded",
            ["Check that the file plays in a media player; re-export it as H.264 MP4 if not."],
        )
    chosen = select_frames(scores, n)
    wanted = set(chosen)
    images: dict[int, Image.Image] = {}
    got: set[int] = set()
    for i, frame in enumerate(_frames(path)):
        if i in wanted:
            image = resize_to_max(_upright(frame.to_image().convert("RGB"), _rotation(frame)), max_size)[0]
            if sink is not None:
                sink(i, image)
            else:
                images[i] = image
            got.add(i)
            if progress:
                progress("extract", len(got), len(chosen))
        if i >= chosen[-1]:
            break
    missing = [i for i in chosen if i not in got]
    if missing:  # a second decode that disagrees with the first: a broken stream
        raise CaptureError(f"{path.name}: frames {missing[:5]} decoded once but not twice; the file is damaged")
    return VideoFrames(
        images=[images[i] for i in chosen if i in images], indices=chosen,
        sharpness=[scores[i] for i in chosen], num_frames=len(scores), fps=fps,
    )


def encode_video(images: list, out: str | Path, fps: int = 5, width: int | None = 540,
                 codec: str = "libx264", rotation: int = 0) -> Path:
    """Encode images (paths or Pillow images) as an H.264 MP4 (yuv420p) with PyAV.

    ``width``: output width (height follows, rounded to even); ``None`` keeps the size.
    ``rotation``: display rotation written to the stream (degrees counter-clockwise), as phones do.
    Used by the tests and benchmarks to make a video from the fox frames.
    """
    import av

    out = Path(out)
    first = images[0] if isinstance(images[0], Image.Image) else Image.open(images[0])
    w, h = first.size
    if width:
        w, h = width, round(h * width / w)
    w, h = w - w % 2, h - h % 2
    with av.open(str(out), mode="w") as container:
        stream = container.add_stream(codec, rate=fps)
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        if rotation:
            stream.set_display_rotation(rotation)
        for item in images:
            im = item if isinstance(item, Image.Image) else Image.open(item)
            im = im.convert("RGB").resize((w, h), Image.Resampling.LANCZOS)
            for packet in stream.encode(av.VideoFrame.from_image(im)):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return out
