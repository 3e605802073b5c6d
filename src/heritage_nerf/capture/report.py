"""The capture health report (printed, and saved as ``SCENE_DIR/capture_report.json``) and its verdict."""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field

from heritage_nerf.capture.options import CaptureError

ADVICE_OVERLAP = (
    "Give every part of the object at least three views: move 10-20 degrees between photos and keep "
    "60-80 % overlap between neighbours."
)
ADVICE_BLUR = "Avoid blur: hold still or move slowly, use more light, and focus on the object."
ADVICE_EXHAUSTIVE = "Match every pair of images with --matcher exhaustive (slower, but finds non-neighbour overlaps)."
ADVICE_FRAMES = "Keep more frames of the video with --frames (e.g. 150)."
ADVICE_TEXTURE = "Plain, shiny or moving surfaces give few features: include textured surroundings in the frame."


@dataclass
class CaptureReport:
    """Health of one capture.

    Attributes:
        source: what was given (``"images"``, ``"video"`` or ``"rgbd"``) and ``source_path``.
        images_in: images given to SfM (usable photos, chosen video frames, RGB-D frames with a pose).
        images_registered: images with a recovered (or, for RGB-D, given) pose in the kept model.
        mean_reprojection_error: pixels, over the kept model's points (``None`` for RGB-D).
        points: 3D points of the kept model (back-projected depth samples for RGB-D).
        models: how many separate models the mapper made (only the largest is kept).
        cameras: how many sets of intrinsics were used.
        skipped: ``[{"file", "reason"}]`` inputs that could not be used.
        unregistered: names of images SfM could not place.
        timings: seconds per step (``frames``, ``images``, ``features``, ``matching``, ``mapping``, ...).
        ok: whether the capture passed the health check.
        advice: what to change when it did not (or warnings when it did).
    """

    source: str
    source_path: str
    images_in: int = 0
    images_registered: int = 0
    mean_reprojection_error: float | None = None
    points: int = 0
    models: int = 0
    cameras: int = 0
    camera_model: str = ""
    matcher: str = ""
    kind: str = ""
    skipped: list[dict] = field(default_factory=list)
    unregistered: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    video: dict | None = None
    ok: bool = False
    advice: list[str] = field(default_factory=list)
    extra: dict = field(default_factory=dict)

    @contextmanager
    def step(self, name: str):
        """Time a step: ``with report.step("features"): ...`` adds to ``timings[name]``."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[name] = round(self.timings.get(name, 0.0) + time.perf_counter() - t0, 3)

    def to_json(self) -> dict:
        return asdict(self)

    def format(self) -> str:
        """Human-readable summary, one fact per line."""
        lines = [f"capture report ({self.source}: {self.source_path})"]
        if self.video:
            lines.append(
                f"  video            {self.video['num_frames']} frames, {self.video['fps']:.2f} fps, "
                f"kept {len(self.video['indices'])}"
            )
        lines.append(f"  images in        {self.images_in}")
        share = f" ({100.0 * self.images_registered / self.images_in:.0f} %)" if self.images_in else ""
        lines.append(f"  registered       {self.images_registered}{share}")
        if self.mean_reprojection_error is not None:
            lines.append(f"  reprojection     {self.mean_reprojection_error:.3f} px (mean)")
        lines.append(f"  points           {self.points}")
        sd = self.extra.get("sparse_depth")
        if sd and sd.get("images"):
            lines.append(f"  sparse depth     {sd['total']} samples, {sd['min']}-{sd['max']} per image "
                         f"(median {sd['median']:.0f})")
        if self.models > 1:
            lines.append(f"  models           {self.models} (kept the largest)")
        ext = self.extra.get("extended")
        if ext:
            shift = ext["camera_shift"]
            lines.append(f"  added            {ext['added_registered']} of {ext['added']} new photos to "
                         f"{ext['previous_images']} ({self.extra.get('registration', '')})")
            lines.append(f"  same frame       the previous photos' cameras moved {100 * shift['max_of_extent']:.3f} % "
                         "of the scene's extent at most")
        cc = self.extra.get("color_camera")
        if cc:
            lines.append(f"  colour camera    {cc['focal_px']:.1f} px focal (depth camera {cc['depth_focal_px']:.1f}); "
                         f"depth {cc['depth']}")
        if self.cameras:
            lines.append(f"  cameras          {self.cameras} x {self.camera_model}")
        if self.skipped:
            lines.append(f"  skipped          {len(self.skipped)} file(s):")
            lines += [f"    {s['file']}: {s['reason']}" for s in self.skipped[:20]]
            if len(self.skipped) > 20:
                lines.append(f"    ... and {len(self.skipped) - 20} more")
        if self.unregistered:
            more = " ..." if len(self.unregistered) > 10 else ""
            lines.append(f"  not registered   {', '.join(self.unregistered[:10])}{more}")
        if self.timings:
            lines.append("  seconds          " + ", ".join(f"{k} {v:.1f}" for k, v in self.timings.items()))
        lines.append(f"  verdict          {'ok' if self.ok else 'NOT USABLE'}")
        return "\n".join(lines)


def check_health(report: CaptureReport, min_registered: int = 3, min_ratio: float = 0.5) -> None:
    """Set ``report.ok``; raise :class:`CaptureError` (carrying the report) when too few registered.

    Unusable: fewer than ``min_registered`` registered images, or fewer than ``min_ratio`` of the
    images in.
    """
    n, k = report.images_in, report.images_registered
    too_few = k < min_registered
    too_small_share = n > 0 and k < min_ratio * n
    if not (too_few or too_small_share):
        report.ok = True
        if k < n:
            report.advice.append(f"{n - k} image(s) could not be placed and were left out of the scene.")
        return
    report.ok = False
    advice = [ADVICE_OVERLAP, ADVICE_BLUR]
    if report.matcher == "sequential":
        advice.append(ADVICE_EXHAUSTIVE)
    if report.source == "video":
        advice.append(ADVICE_FRAMES)
    if report.points < 100:
        advice.append(ADVICE_TEXTURE)
    report.advice = advice
    why = f"fewer than {min_registered}" if too_few else f"under {min_ratio:.0%} of them"
    raise CaptureError(f"only {k} of {n} images could be registered ({why}); no scene was written", advice, report)
