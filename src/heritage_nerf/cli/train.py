"""``hnerf train``: train a feature mesh on a scene directory."""

from __future__ import annotations

import sys

from heritage_nerf.cli.main import UsageError


def register(sub) -> None:
    p = sub.add_parser("train", help="train a feature mesh on posed images",
                       description="Train the hash-coded feature texture mesh on a scene directory.")
    p.add_argument("--data", required=True, help="scene directory (Blender, transforms.json or LLFF)")
    p.add_argument("--out", required=True, help="run directory to write (config, checkpoint, metrics)")
    p.add_argument("--preset", default="fast", help="tiny | fast | quality (default: fast)")
    p.add_argument("--downscale", type=int, default=1, help="downscale images by N at load time")
    p.add_argument("--minutes", type=float, help="wall-clock budget of the whole schedule")
    p.add_argument("--steps", type=int, help="optimiser steps of the whole schedule")
    p.add_argument("--device", default="auto", help="auto | cpu | cuda")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--kind", choices=("object", "unbounded", "forward", "room"),
                   help="override the scene kind (default: the scene's own, written by hnerf process): "
                        "object = bounded cube, unbounded = cube + contracted surroundings, "
                        "forward = NDC grid, room = cameras inside")
    p.set_defaults(func=run)


def run(args) -> int:
    from heritage_nerf.cli.progress import ProgressBar
    from heritage_nerf.training import PRESETS, RunError, train

    if not args.resume and args.preset not in PRESETS:
        raise UsageError(f"unknown preset {args.preset!r}; choose one of {', '.join(PRESETS)}")
    if args.minutes is not None and args.minutes <= 0:
        raise UsageError("--minutes must be positive")
    if args.steps is not None and args.steps <= 0:
        raise UsageError("--steps must be positive")
    try:
        result = train(args.data, args.out, preset=args.preset, minutes=args.minutes, steps=args.steps,
                       downscale=args.downscale, device=args.device, resume=args.resume,
                       sink=ProgressBar(), kind=args.kind)
    except RunError as e:
        raise UsageError(str(e))
    if result["interrupted"]:
        print(f"interrupted at step {result['step']}; checkpoint saved. Continue with:\n"
              f"  hnerf train --data {args.data} --out {args.out} --resume", file=sys.stderr)
        return 130
    space = result.get("space", {})
    print(f"trained {result['step']} steps in {result['elapsed']:.0f} s -> {args.out} "
          f"(scene kind {result.get('kind', '?')}, grid space {space.get('kind', '?')}, {space.get('res', '?')}^3)")
    print(f"evaluate with: hnerf eval --run {args.out}")
    return 0
