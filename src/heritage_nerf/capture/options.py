"""Options of ``hnerf process`` and the one error type of the capture package."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

MATCHERS = ("exhaustive", "sequential")
# COLMAP camera models whose parameters map onto transforms.json's (fl_x, fl_y, cx, cy, k1, k2, p1, p2).
CAMERA_MODELS = ("OPENCV", "SIMPLE_RADIAL", "RADIAL", "PINHOLE", "SIMPLE_PINHOLE")
KINDS = ("auto", "object", "forward", "room")
CAMERA_SHARING = ("auto", "single", "per_image")
DEVICES = ("auto", "cpu", "cuda")
MIN_FOR_HOLDOUT = 5
"""Fewest images of a capture before any is held out (below it, every view is needed to train)."""


class CaptureError(Exception):
    """A capture that cannot become a scene; the message says why, ``advice`` what to do.

    Attributes:
        message: one line saying what is wrong ("only 2 of 9 images registered").
        advice: short sentences the user can act on (more overlap, less blur, ...).
        report: the :class:`~heritage_nerf.capture.report.CaptureReport` so far, or ``None``.
    """

    def __init__(self, message: str, advice: list[str] | None = None, report=None):
        super().__init__(message)
        self.message = message
        self.advice = list(advice or [])
        self.report = report

    def __str__(self) -> str:
        if not self.advice:
            return self.message
        return self.message + "\n" + "\n".join(f"  - {a}" for a in self.advice)


@dataclass
class CaptureOptions:
    """How a capture becomes a scene. Every field has a default that suits a phone capture on a laptop."""

    max_size: int = 1600
    """Longest side, in pixels, of the images written to the scene (and fed to SfM); larger ones are
    downscaled, smaller ones are kept as they are."""

    frames: int | None = None
    """Video: how many frames to keep, evenly spread over the video (default 100, capped at the number
    of frames). RGB-D: how many frames to keep, evenly spread (default: all)."""

    matcher: str | None = None
    """``"exhaustive"`` (every pair; photo sets) or ``"sequential"`` (neighbours in file order plus a
    loop closure between the first and last frames; video). ``None`` picks by input: exhaustive for
    photos, sequential for video."""

    camera_model: str = "OPENCV"
    """COLMAP camera model: OPENCV (fx, fy, cx, cy, k1, k2, p1, p2), SIMPLE_RADIAL (f, cx, cy, k),
    RADIAL, PINHOLE or SIMPLE_PINHOLE."""

    camera_sharing: str = "auto"
    """``"auto"``: one set of intrinsics per device (same EXIF make/model and image size; video is one
    device); ``"single"``: one for all images; ``"per_image"``: one per image."""

    kind: str = "auto"
    """Scene kind written as ``hnerf_kind``: ``"object"``, ``"forward"``, ``"room"``, or ``"auto"``
    (guessed from the camera layout; RGB-D defaults to ``"room"``)."""

    device: str = "auto"
    """Where SIFT runs: ``"auto"`` (CUDA when pycolmap was built with it), ``"cpu"`` or ``"cuda"``."""

    num_threads: int = 0
    """CPU threads for COLMAP; 0 means every core of this machine."""

    max_features: int = 8192
    """Most SIFT features kept per image."""

    seed: int = 0
    """Random seed of COLMAP's RANSAC and mapper, so that reruns agree."""

    overwrite: bool = False
    """Replace an existing, non-empty output directory (otherwise that is an error)."""

    keep_database: bool = False
    """Keep COLMAP's ``database.db`` (features and matches, ~1 MB per image) under ``colmap/``."""

    min_registered: int = 3
    """Fewest registered images for a usable scene."""

    min_registered_ratio: float = 0.5
    """Smallest share of the input images that must register for a usable scene."""

    verbose: bool = False
    """Let COLMAP print its own log (otherwise only errors)."""

    extra: dict = field(default_factory=dict)
    """Free-form provenance copied into ``capture_report.json`` (e.g. a server's job id)."""

    holdout: int = 8
    """Every ``holdout``-th image (sorted by name, the first included) is held out of training for
    evaluation, written as the scene's ``test_filenames`` (the rest is ``train_filenames``); 0 =
    none held out. Captures with fewer than :data:`MIN_FOR_HOLDOUT` images hold none out."""

    train_on_all: bool = False
    """Train on the held-out images too (``train_filenames`` lists every image): the final model
    sees every photo, and an evaluation on ``test_filenames`` is no longer on unseen views."""

    color_focal: float | None = None
    """RGB-D: the colour camera's focal length in pixels of its own images, when it is not the
    depth camera's (the depth maps are then reprojected into the colour camera, capture/rgbd).
    None: the layout's own rule (7-Scenes with its published depth intrinsics, 585 px: the colour
    camera's 525 px -- COLMAP's self-calibration of the redkitchen colour frames gives 523.6 /
    522.4 -- otherwise the intrinsics file for both); 0: the intrinsics file for both."""

    def threads(self) -> int:
        return self.num_threads if self.num_threads > 0 else (os.cpu_count() or 1)

    def validate(self) -> None:
        """Raise :class:`CaptureError` for a value outside the documented choices."""
        if self.max_size < 64:
            raise CaptureError(f"--max-size {self.max_size} is too small (use at least 64 px)")
        if self.holdout < 0 or self.holdout == 1:
            raise CaptureError(f"holdout {self.holdout}: give 0 (none) or N >= 2 (every N-th image held out)")
        if self.color_focal is not None and not (self.color_focal == 0 or 10 <= self.color_focal <= 1e5):
            raise CaptureError(f"--color-focal {self.color_focal}: give the colour camera's focal length in "
                               "pixels (0: the same as the depth camera's)")
        if self.frames is not None and self.frames < 1:
            raise CaptureError(f"--frames {self.frames}: need at least 1 frame")
        if self.matcher is not None and self.matcher not in MATCHERS:
            raise CaptureError(f"unknown matcher {self.matcher!r}; choose one of {', '.join(MATCHERS)}")
        if self.camera_model not in CAMERA_MODELS:
            raise CaptureError(
                f"unsupported camera model {self.camera_model!r}; choose one of {', '.join(CAMERA_MODELS)}"
            )
        for name, value, choices in (
            ("kind", self.kind, KINDS),
            ("camera_sharing", self.camera_sharing, CAMERA_SHARING),
            ("device", self.device, DEVICES),
        ):
            if value not in choices:
                raise CaptureError(f"unknown {name} {value!r}; choose one of {', '.join(choices)}")
