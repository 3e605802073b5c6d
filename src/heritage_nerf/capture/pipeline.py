"""The three captures: photos, a video, RGB-D frames -> a scene directory that ``hnerf train`` reads.

``progress(step, done, total)`` is called as work advances; steps are ``images``, ``frames`` (video
scan), ``extract`` (video frames kept), ``features``, ``matching``, ``mapping``, ``depth`` (RGB-D
frames, or the sparse depth of SfM images) and ``writing``. Each function returns the
:class:`CaptureReport` of a written scene, or raises :class:`CaptureError` (with advice and the
report so far) and leaves no directory behind.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Callable

import numpy as np

from heritage_nerf.capture import frames as video_frames
from heritage_nerf.capture import rgbd, sparse_depth
from heritage_nerf.capture.geometry import c2w_opencv_to_opengl, w2c_opencv_to_c2w_opengl
from heritage_nerf.capture.images import exif_gps, load_folder
from heritage_nerf.capture.normalize import compute_normalization, guess_kind
from heritage_nerf.capture.options import MIN_FOR_HOLDOUT, CaptureError, CaptureOptions
from heritage_nerf.capture.report import ADVICE_OVERLAP, CaptureReport, check_health
from heritage_nerf.capture.sfm import SfmImage, run_sfm
from heritage_nerf.capture.writer import SceneStaging, holdout_split, make_transforms
from heritage_nerf.measure.scale import scale_from_gps

Progress = Callable[[str, int, int], None]
DEFAULT_VIDEO_FRAMES = 100
MIN_IMAGES = 3


def _tick(progress: Progress | None, step: str, done: int, total: int) -> None:
    if progress:
        progress(step, done, total)


def process_images(src_dir: str | Path, out_dir: str | Path, options: CaptureOptions | None = None,
                   progress: Progress | None = None) -> CaptureReport:
    """Photos in ``src_dir`` (JPEG/PNG/..., EXIF-rotated, unreadable files skipped) -> SfM scene."""
    options = options or CaptureOptions()
    options.validate()
    src = Path(src_dir)
    if not src.is_dir():
        raise CaptureError(f"{src} is not a folder", ["Pass the folder that holds the photos with --images."])
    stage = SceneStaging(out_dir, options.overwrite)  # checks the target before any work
    report = CaptureReport("images", str(src), extra=dict(options.extra))
    with report.step("images"):
        loaded, skipped = load_folder(src, options.max_size, progress)
    report.skipped = skipped
    if not loaded and not skipped:
        raise CaptureError(f"{src} is empty", ["Put the photos (JPEG or PNG) in the folder."], report)
    if not loaded:
        raise CaptureError(
            f"no usable image in {src} ({len(skipped)} file(s) skipped: not images or damaged)",
            ["Pass a folder of JPEG or PNG photos; re-copy any damaged (truncated) files."], report,
        )
    if len(loaded) < MIN_IMAGES:
        raise CaptureError(
            f"only {len(loaded)} usable image(s) in {src}; SfM needs at least {MIN_IMAGES} overlapping photos",
            [ADVICE_OVERLAP], report,
        )
    matcher = options.matcher or "exhaustive"
    with stage:
        with report.step("images"):
            for i, im in enumerate(loaded):
                stage.write_image(im.name, im.image)
                _tick(progress, "writing", i + 1, len(loaded))
        # one camera per device and focal length (a zoom lens at two settings is two cameras)
        sfm_images = [SfmImage(im.name, im.image.width, im.image.height, im.focal_px,
                               im.device + (round(im.focal_px, 1) if im.focal_px else None,)) for im in loaded]
        gps = {im.name: exif_gps(im.source) for im in loaded}
        return _sfm_scene(stage, sfm_images, report, options, matcher, progress,
                          gps={k: v for k, v in gps.items() if v})


def process_video(video: str | Path, out_dir: str | Path, options: CaptureOptions | None = None,
                  progress: Progress | None = None) -> CaptureReport:
    """A video -> ``options.frames`` sharp, evenly spread frames -> SfM scene (sequential matching)."""
    options = options or CaptureOptions()
    options.validate()
    path = Path(video)
    if not path.is_file():
        raise CaptureError(f"{path} is not a file", ["Pass a video file (MP4, MOV, ...) with --video."])
    stage = SceneStaging(out_dir, options.overwrite)
    report = CaptureReport("video", str(path), extra=dict(options.extra))
    n = options.frames or DEFAULT_VIDEO_FRAMES
    matcher = options.matcher or "sequential"
    if options.camera_sharing == "auto":  # one video, one device
        options = replace(options, camera_sharing="single")
    with stage:
        sfm_images: list[SfmImage] = []

        def keep(idx, image):  # frames go straight to disk, not held in memory
            name = f"frame_{idx:06d}.png"
            stage.write_image(name, image)
            sfm_images.append(SfmImage(name, image.width, image.height, None, ("video", image.width, image.height)))

        with report.step("frames"):
            vf = video_frames.extract_frames(path, n, options.max_size, progress, sink=keep)
        report.video = {"num_frames": vf.num_frames, "fps": vf.fps, "indices": vf.indices,
                        "sharpness": [round(s, 2) for s in vf.sharpness]}
        if len(sfm_images) < MIN_IMAGES:
            raise CaptureError(
                f"{path.name} has only {vf.num_frames} decodable frame(s); SfM needs at least {MIN_IMAGES}",
                ["Record a longer video that moves around the object."], report,
            )
        return _sfm_scene(stage, sfm_images, report, options, matcher, progress)


def _sfm_scene(stage: SceneStaging, images: list[SfmImage], report: CaptureReport, options: CaptureOptions,
               matcher: str, progress: Progress | None, gps: dict | None = None) -> CaptureReport:
    report.matcher, report.camera_model, report.images_in = matcher, options.camera_model, len(images)
    res = run_sfm(stage.images_dir, images, stage.colmap_dir, options, matcher, report, progress)
    report.images_registered = len(res.names)
    report.mean_reprojection_error = round(res.mean_reprojection_error, 4)
    report.points = len(res.points)
    report.unregistered = res.unregistered
    if res.weak:
        report.extra["weak_registrations"] = res.weak
        report.advice.append(f"left out {len(res.weak)} image(s) that SfM placed on too few points to trust: "
                             + ", ".join(res.weak[:5]))
    check_health(report, options.min_registered, options.min_registered_ratio)
    with report.step("normalise"):
        c2w = w2c_opencv_to_c2w_opengl(res.w2c)
        kind = guess_kind(c2w) if options.kind == "auto" else options.kind
        report.kind = kind
        norm, aabb = compute_normalization(c2w, res.points, kind)
        c2w_n = norm.apply_c2w(c2w)
        for name in res.unregistered:
            stage.remove_image(name)
        frames = [{"file_path": f"images/{n}", "transform_matrix": _nested(m)} for n, m in zip(res.names, c2w_n)]
        cameras = [res.cameras[c] for c in res.camera_of]
        points_n = norm.apply_points(res.points)
    with report.step("sparse_depth"):  # the depth supervision of a photo capture
        _write_sparse_depth(stage, res, frames, cameras, c2w_n, points_n, report, progress)
    transforms = make_transforms(frames, cameras, kind, aabb, norm.to_json("arbitrary (SfM, no metric scale)"),
                                 report.source, split=_split(frames, options, report))
    # a rough metric scale from the photos' GPS, labelled as such (measure/scale; hnerf scale sets a true one)
    prior = scale_from_gps({n: m[:3, 3] for n, m in zip(res.names, c2w_n)}, gps or {})
    if prior is not None:
        transforms["scale"] = prior.to_json()
    report.extra["scale"] = (prior.to_json() if prior is not None else
                             {"method": "none", "photos_with_gps": len(gps or {}),
                              "note": "unscaled: set a known length with hnerf scale"})
    stage.commit(transforms, points_n, res.colors, report)
    return report


def process_rgbd(src_dir: str | Path, out_dir: str | Path, options: CaptureOptions | None = None,
                 progress: Progress | None = None) -> CaptureReport:
    """RGB-D frames with poses (7-Scenes or ScanNet layout) -> scene with per-frame metric depth."""
    options = options or CaptureOptions()
    options.validate()
    stage = SceneStaging(out_dir, options.overwrite)
    report = CaptureReport("rgbd", str(src_dir), extra=dict(options.extra))
    found, skipped, layout = rgbd.find_frames(Path(src_dir))
    found = rgbd.with_color_focal(found, options.color_focal)
    report.skipped, report.extra["layout"] = skipped, layout
    if found and found[0].k_color is not None:
        report.extra["color_camera"] = {"focal_px": float(found[0].k_color[0, 0]),
                                        "depth_focal_px": float(found[0].k[0, 0]),
                                        "depth": "reprojected into the colour camera"}
    if options.frames and options.frames < len(found):
        keep = np.unique(np.round(np.linspace(0, len(found) - 1, options.frames)).astype(int))
        found = [found[i] for i in keep]
    report.images_in = report.images_registered = len(found)
    report.camera_model, report.cameras = "PINHOLE", 1
    if len(found) < options.min_registered:
        raise CaptureError(f"only {len(found)} usable RGB-D frame(s) in {src_dir}; "
                           f"need at least {options.min_registered}",
                           ["Check that every frame has colour, depth and a valid pose file."], report)
    with stage:
        frames, cameras, pts, cols = [], [], [], []
        with report.step("depth"):
            for i, f in enumerate(found):
                color, depth, k = rgbd.load_frame(f, options.max_size)
                frames.append({"file_path": stage.write_image(f"{f.name}.png", color),
                               "depth_file_path": stage.write_depth(f"{f.name}.png", depth),
                               "c2w_cv": f.c2w})
                cameras.append({"camera_model": "PINHOLE", "fl_x": k[0, 0], "fl_y": k[1, 1], "cx": k[0, 2],
                                "cy": k[1, 2], "w": color.width, "h": color.height,
                                "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0})
                p, c = rgbd.backproject(depth, k, f.c2w, np.asarray(color))
                pts.append(p)
                cols.append(c)
                _tick(progress, "depth", i + 1, len(found))
        points, colors = np.concatenate(pts), np.concatenate(cols)
        report.points = len(points)
        check_health(report, options.min_registered, options.min_registered_ratio)
        with report.step("normalise"):
            c2w = c2w_opencv_to_opengl(np.stack([f.pop("c2w_cv") for f in frames]))
            kind = "room" if options.kind == "auto" else options.kind
            report.kind = kind
            norm, aabb = compute_normalization(c2w, points, kind)
            for f, m in zip(frames, norm.apply_c2w(c2w)):
                f["transform_matrix"] = _nested(m)
            transforms = make_transforms(frames, cameras, kind, aabb, norm.to_json("metres"), "rgbd",
                                         depth_scale=norm.scale, split=_split(frames, options, report))
        stage.commit(transforms, norm.apply_points(points), colors, report)
    return report


def _write_sparse_depth(stage: SceneStaging, res, frames: list[dict], cameras: list[dict], c2w_n: np.ndarray,
                        points_n: np.ndarray, report: CaptureReport, progress: Progress | None) -> None:
    """Per registered image, its track points as sparse depth (``frames[i]["sparse_depth_path"]``)."""
    counts = []
    for i, (name, frame, cam) in enumerate(zip(res.names, frames, cameras)):
        xy, idx = res.observations.get(name, (np.zeros((0, 2)), np.zeros(0, np.int64)))
        samples = sparse_depth.frame_sparse_depth(c2w_n[i], cam, xy, points_n, idx, res.track_lengths)
        frame["sparse_depth_path"] = stage.write_sparse_depth(name, samples)
        counts.append(len(samples["depth"]))
        _tick(progress, "depth", i + 1, len(frames))
    report.extra["sparse_depth"] = sparse_depth.summary(counts)


def _split(frames: list[dict], options: CaptureOptions, report: CaptureReport) -> tuple[list[str], list[str]]:
    """The train / held-out lists of the scene (recorded in the report's ``extra``)."""
    every = options.holdout if len(frames) >= MIN_FOR_HOLDOUT else 0
    train, test = holdout_split([f["file_path"] for f in frames], every, options.train_on_all)
    report.extra["held_out"] = {"every": every, "images": [Path(p).name for p in test],
                                "trained_on": bool(options.train_on_all or not test)}
    if options.holdout and not every:
        report.advice.append(f"only {len(frames)} images registered: none held out for evaluation "
                             f"(needs {MIN_FOR_HOLDOUT})")
    return train, test


def _nested(m: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.asarray(m)]
