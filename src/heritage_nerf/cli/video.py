"""``hnerf render --asset ASSET_DIR --camera-path PATH.json --out video.mp4``: a camera path as an MP4.

Helper of the ``render`` subcommand (cli/render.py): :func:`add_arguments` adds the options to its
parser, :func:`run_camera_path` does the work when ``--camera-path`` is given.
"""

from __future__ import annotations

import sys

from heritage_nerf.cli.errors import UsageError


def add_arguments(parser) -> None:
    parser.add_argument("--camera-path", metavar="PATH.json",
                        help="with --asset: render this camera path (docs/camera-path.md) to the "
                             "H.264 MP4 file --out")
    parser.add_argument("--width", type=int, help="video width (default: the path's, else 800)")
    parser.add_argument("--height", type=int, help="video height (default: the path's, else 800)")


def run_camera_path(args) -> int:
    """Render ``args.camera_path`` of ``args.asset`` into ``args.out``; returns 0."""
    from tqdm import tqdm

    from heritage_nerf.bake.manifest import AssetError
    from heritage_nerf.render.camera_path import CameraPathError, load_camera_path
    from heritage_nerf.render.video import VideoError, render_path_video, video_size

    if not getattr(args, "asset", None):
        raise UsageError("--camera-path renders a baked asset: give --asset ASSET_DIR")
    if not str(args.out).lower().endswith(".mp4"):
        raise UsageError(f"--out {args.out}: with --camera-path, --out is the video file (name.mp4)")
    device = getattr(args, "device", None) or "auto"
    try:
        from heritage_nerf.training.run import RunError, resolve_device

        try:
            device = resolve_device(device)
        except RunError as e:
            raise UsageError(str(e)) from None
        path = load_camera_path(args.camera_path)
        w, h = video_size(path, args.width, args.height)
        bar = tqdm(total=path.num_frames, desc="render", unit="frame", file=sys.stderr, disable=None)

        def progress(done: int, total: int) -> None:
            bar.update(done - bar.n)

        try:
            info = render_path_video(args.asset, path, args.out, w, h, progress, device=device)
        finally:
            bar.close()
    except (CameraPathError, AssetError, VideoError) as e:
        raise UsageError(str(e)) from None
    print(f"wrote {info['frames']} frames ({info['width']}x{info['height']}, {info['fps']:g} fps, "
          f"{info['bytes'] / 1e6:.2f} MB) to {info['path']}")
    return 0
