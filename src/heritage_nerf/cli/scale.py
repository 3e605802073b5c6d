"""``hnerf scale``: set (or show) the metric scale of a scene or a baked asset."""

from __future__ import annotations

import json

from heritage_nerf.cli.errors import UsageError


def register(sub) -> None:
    p = sub.add_parser(
        "scale", help="set or show the metric scale of a scene or a baked asset",
        description="Record how many metres one scene unit is, from a length measured on site: the "
                    "distance between two photos' camera centres (--cameras) or between two points "
                    "picked in the viewer (--points, scene units). Without a length, print the stored "
                    "scale. The trained model is never changed; only transforms.json / manifest.json.")
    p.add_argument("target", metavar="SCENE_OR_ASSET_DIR",
                   help="a scene (with transforms.json) or a baked asset (with manifest.json)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--cameras", nargs=2, metavar=("IMG_A", "IMG_B"),
                   help="two registered photos (file names) whose camera centres --distance apart")
    g.add_argument("--points", nargs=6, type=float, metavar=("XA", "YA", "ZA", "XB", "YB", "ZB"),
                   help="two points in scene units (as the viewer shows them) --distance apart")
    g.add_argument("--unset", action="store_true", help="forget the scale (the scene becomes unscaled)")
    p.add_argument("--distance", type=float, metavar="M", help="the true distance in metres")
    p.add_argument("--scene", metavar="SCENE_DIR",
                   help="with --cameras on an asset: the scene whose cameras to read "
                        "(default: the scene the asset was baked from)")
    p.add_argument("--json", action="store_true", help="print the scale as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from heritage_nerf.measure.scale import (
        UNSCALED,
        ScaleError,
        read_scale,
        scale_from_cameras,
        scale_from_points,
        write_scale,
    )

    target = Path(args.target)
    if not target.is_dir():
        raise UsageError(f"{target} is not a directory: give a scene directory or a baked asset directory")
    try:
        if args.cameras or args.points:
            if args.distance is None:
                raise UsageError("give the true distance with --distance METRES")
            if args.points:
                scale = scale_from_points(args.points[:3], args.points[3:], args.distance)
            else:
                scene = Path(args.scene) if args.scene else _asset_scene(target)
                transforms = json.loads((scene / "transforms.json").read_text())
                scale = scale_from_cameras(transforms, args.cameras[0], args.cameras[1], args.distance)
            written = write_scale(target, scale)
            print(f"scale set: {scale.metres_per_unit:.6g} m per unit ({scale.note}); wrote {written}")
        elif args.unset:
            written = write_scale(target, UNSCALED)
            print(f"scale removed; wrote {written}")
        elif args.distance is not None:
            raise UsageError("--distance needs --cameras IMG_A IMG_B or --points XA YA ZA XB YB ZB")
        scale = read_scale(target)
    except ScaleError as e:
        raise UsageError(str(e)) from None
    if args.json:
        print(json.dumps(scale.to_json()))
    elif not (args.cameras or args.points or args.unset):
        print("unscaled (no scale set)" if not scale.scaled else
              f"{scale.metres_per_unit:.6g} m per unit, method {scale.method}"
              + (f", residual {scale.residual * 100:.2g} %" if scale.residual else "") + f": {scale.note}")
    return 0


def _asset_scene(target):
    """The scene directory: ``target`` itself, or the one a baked asset's manifest names."""
    from pathlib import Path

    if (target / "transforms.json").is_file():
        return target
    m = target / "manifest.json"
    if m.is_file():
        src = json.loads(m.read_text()).get("source", {})
        data = src.get("data") or src.get("scene")
        if data and (Path(data) / "transforms.json").is_file():
            return Path(data)
        raise UsageError(f"the scene this asset was baked from ({data}) is not here: give it with --scene SCENE_DIR")
    raise UsageError(f"{target} has neither transforms.json nor manifest.json")
