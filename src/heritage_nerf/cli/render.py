"""``hnerf render``: render a run's (or a baked asset's) views of a split to PNG files, or a camera
path of an asset to an MP4 video (``--camera-path``, see cli/video.py)."""

from __future__ import annotations

import sys
from pathlib import Path

from heritage_nerf.cli import video
from heritage_nerf.cli.main import UsageError

OUTPUTS = ("rgb", "depth", "alpha")


def register(sub) -> None:
    p = sub.add_parser("render", help="render views to PNG",
                       description="Render the views of a split with a trained run (one PNG per view, "
                                   "named after the view's image).")
    p.add_argument("--run", help="run directory")
    p.add_argument("--asset", help="baked asset directory (rendered with the reference renderer)")
    p.add_argument("--out", required=True, help="output directory (with --camera-path: the .mp4 file)")
    p.add_argument("--data", help="scene directory (default: the run's)")
    p.add_argument("--split", default="test", help="split whose cameras to render (default: test)")
    p.add_argument("--downscale", type=int, help="downscale at load time (default: the run's)")
    p.add_argument("--output", default="rgb", choices=OUTPUTS,
                   help="rgb, depth (16-bit PNG, see --depth-scale) or alpha (coverage)")
    p.add_argument("--model", default="binary", choices=("binary", "continuous"),
                   help="binary (the shipped model, default) or continuous")
    p.add_argument("--depth-scale", type=float, default=1000.0,
                   help="depth PNG value per world unit (default 1000: millimetres for metric scenes)")
    p.add_argument("--device", default="auto", help="auto | cpu | cuda")
    video.add_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np
    from tqdm import tqdm

    from heritage_nerf.data import load_scene
    from heritage_nerf.eval.run_eval import shipped_render_options
    from heritage_nerf.files import png_bytes, to_uint8, write_atomic
    from heritage_nerf.models.views import render_view, scene_camera
    from heritage_nerf.training import RunError, load_model

    if bool(args.run) == bool(args.asset):
        raise UsageError("give exactly one of --run RUN_DIR or --asset ASSET_DIR")
    if args.camera_path:
        return video.run_camera_path(args)
    if args.asset:
        from heritage_nerf.bake.manifest import AssetError
        from heritage_nerf.render.cli import cli_render_asset

        try:
            return cli_render_asset(args)
        except AssetError as e:
            raise UsageError(str(e))
    try:
        model, info, _, extra = load_model(args.run, args.device)
    except RunError as e:
        raise UsageError(str(e))
    scene = load_scene(args.data or info.data, args.split, info.downscale if args.downscale is None else args.downscale)
    bg = scene.background if scene.background is not None else extra["background"]
    binary = args.model == "binary"
    opts = shipped_render_options(info.config) if binary else {}
    out = Path(args.out)
    for i in tqdm(range(scene.num_images), desc="render", unit="view", file=sys.stderr):
        r = render_view(model, scene_camera(scene, i), bg, binary=binary, continuous=not binary, **opts)
        key = "_binary" if binary else ""
        if args.output == "rgb":
            img = to_uint8(r["rgb" + key].clamp(0, 1))
        elif args.output == "alpha":
            img = to_uint8(r["acc" + key].clamp(0, 1))
        else:
            d = r["depth" + key].numpy() * args.depth_scale
            img = np.clip(np.round(d), 0, 65535).astype(np.uint16)
        write_atomic(out / f"{scene.names[i]}.png", png_bytes(img))
    print(f"wrote {scene.num_images} {args.output} images to {out}")
    return 0
