"""``hnerf process``: photos, a video or RGB-D frames -> a scene directory for ``hnerf train``.

Thin: parse, call :mod:`heritage_nerf.capture`, print the health report. A capture that cannot work
prints one message and its advice on stderr and exits with code 2, leaving no scene directory.
"""

from __future__ import annotations

import argparse
import sys

from heritage_nerf.capture.options import CAMERA_MODELS, KINDS, MATCHERS, CaptureError, CaptureOptions


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "process",
        help="photos, a video or RGB-D frames -> a posed scene (COLMAP SfM)",
        description="Turn photos, a video or RGB-D frames into a scene that `hnerf train` accepts. "
        "Writes SCENE_DIR/transforms.json, images/, sparse_points.ply, sparse_depth/ (photos, video) "
        "and capture_report.json.",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--images", metavar="DIR", help="folder of photos (JPEG, PNG, ...)")
    src.add_argument("--video", metavar="FILE", help="video file (decoded with PyAV)")
    src.add_argument("--rgbd", metavar="DIR", help="RGB-D frames with poses (7-Scenes or ScanNet layout)")
    src.add_argument("--posed", metavar="TRANSFORMS",
                     help="a transforms.json whose photos already have poses (instant-ngp, nerfstudio): kept as "
                          "given; SfM on the training photos adds each one's sparse depth (and, for a room or "
                          "forward-facing scene without an aabb, the points' box; capture/posed)")
    p.add_argument("--out", metavar="SCENE_DIR", required=True, help="scene directory to write")
    p.add_argument("--add-to", metavar="PREVIOUS_SCENE",
                   help="with --images: add these photos to a scene processed before, in its coordinate frame "
                        "(registered into its reconstruction when it was processed with --keep-database); the "
                        "new scene is written to --out, the previous one is left as it is")
    p.add_argument("--frames", type=int, metavar="N",
                   help="video: frames to keep (default 100); rgbd: frames to keep (default all)")
    p.add_argument("--max-size", type=int, default=1600, metavar="PX", help="longest image side written (default 1600)")
    p.add_argument("--matcher", choices=MATCHERS,
                   help="default: exhaustive for photos, sequential for video; --posed: each photo with its 12 "
                        "nearest given cameras")
    p.add_argument("--camera-model", choices=CAMERA_MODELS, default="OPENCV",
                   help="COLMAP camera model (default OPENCV)")
    p.add_argument("--camera-sharing", choices=("auto", "single", "per_image"), default="auto",
                   help="intrinsics per device (auto), one for all, or one per image")
    p.add_argument("--kind", choices=KINDS, default="auto", help="scene kind written as hnerf_kind (default: guessed)")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto", help="where SIFT runs")
    p.add_argument("--threads", type=int, default=0, help="CPU threads (default: all cores)")
    p.add_argument("--max-features", type=int, default=8192, help="SIFT features per image (default 8192)")
    p.add_argument("--holdout", type=int, default=8, metavar="N",
                   help="hold out every N-th image (sorted by name) for evaluation, as the scene's "
                        "test_filenames (default 8; 0: none)")
    p.add_argument("--train-on-all", action="store_true",
                   help="list the held-out images for training too (the final model sees every photo; an "
                        "evaluation on them is then not on unseen views)")
    p.add_argument("--color-focal", type=float, metavar="PX",
                   help="rgbd: the colour camera's focal length in pixels when it is not the depth camera's "
                        "(default: 525 for 7-Scenes, whose published 585 is its depth camera's; 0: the "
                        "intrinsics file for both)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing SCENE_DIR")
    p.add_argument("--keep-database", action="store_true", help="keep COLMAP's database.db in SCENE_DIR/colmap")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--verbose", action="store_true", help="show COLMAP's log")
    p.set_defaults(func=run)


def options_from_args(args: argparse.Namespace) -> CaptureOptions:
    return CaptureOptions(
        max_size=args.max_size, frames=args.frames, matcher=args.matcher, camera_model=args.camera_model,
        camera_sharing=args.camera_sharing, kind=args.kind, device=args.device, num_threads=args.threads,
        max_features=args.max_features, overwrite=args.overwrite, keep_database=args.keep_database,
        verbose=args.verbose, holdout=args.holdout, train_on_all=args.train_on_all, color_focal=args.color_focal,
    )


class TqdmProgress:
    """``progress(step, done, total)`` callback drawing one tqdm bar per step on stderr."""

    def __init__(self, enabled: bool = True):
        self.enabled = enabled
        self.bar = None
        self.step = None

    def __call__(self, step: str, done: int, total: int) -> None:
        if not self.enabled:
            return
        from tqdm import tqdm

        if step != self.step:
            self.close()
            self.step = step
            self.bar = tqdm(total=total, desc=f"{step:>9}", unit="it", file=sys.stderr, leave=True,
                            dynamic_ncols=True)
        if self.bar.total != total:
            self.bar.total = total
        self.bar.n = done
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def run(args: argparse.Namespace) -> int:
    from heritage_nerf import capture

    options = options_from_args(args)
    progress = TqdmProgress(enabled=not args.quiet)
    try:
        if args.add_to:
            if not args.images:
                raise CaptureError("--add-to takes new photos: pass them with --images DIR")
            from heritage_nerf.capture.extend import add_images

            report = add_images(args.add_to, args.images, args.out, options, progress)
        elif args.images:
            report = capture.process_images(args.images, args.out, options, progress)
        elif args.video:
            report = capture.process_video(args.video, args.out, options, progress)
        elif args.posed:
            from heritage_nerf.capture.posed import process_posed

            report = process_posed(args.posed, args.out, options, progress)
        else:
            report = capture.process_rgbd(args.rgbd, args.out, options, progress)
    except CaptureError as e:
        progress.close()
        if e.report is not None:
            print(e.report.format(), file=sys.stderr)
        print(f"hnerf process: error: {e.message}", file=sys.stderr)
        for line in e.advice:
            print(f"  - {line}", file=sys.stderr)
        return 2
    progress.close()
    print(report.format())
    for line in report.advice:
        print(f"  note: {line}")
    print(f"scene written to {args.out}")
    return 0
