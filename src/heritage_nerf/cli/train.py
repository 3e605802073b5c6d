"""``hnerf train``: train a feature mesh on a scene directory."""

from __future__ import annotations

import sys

from heritage_nerf.cli.main import UsageError


def register(sub) -> None:
    p = sub.add_parser("train", help="train a feature mesh on posed images",
                       description="Train the hash-coded feature texture mesh on a scene directory.")
    p.add_argument("--data", required=True, help="scene directory (Blender, transforms.json or LLFF)")
    p.add_argument("--out", required=True, help="run directory to write (config, checkpoint, metrics)")
    p.add_argument("--preset", default=None,
                   help="tiny | fast | quality (default: fast on a CPU, quality on a CUDA GPU)")
    p.add_argument("--downscale", type=int, default=None,
                   help="downscale images by N at load time (default: chosen from the image size and the "
                        "preset's texel budget, e.g. 1600 px photos train at 400 px with fast; printed)")
    p.add_argument("--minutes", type=float, help="wall-clock budget of the whole schedule")
    p.add_argument("--steps", type=int, help="optimiser steps of the whole schedule")
    p.add_argument("--device", default="auto", help="auto | cpu | cuda")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--init-from", metavar="RUN",
                   help="start from the model of a previous run of the same capture (photos added with "
                        "hnerf process --add-to); its model shape is kept")
    p.add_argument("--kind", choices=("object", "unbounded", "forward", "room"),
                   help="override the scene kind (default: the scene's own, written by hnerf process): "
                        "object = bounded cube, unbounded = cube + contracted surroundings, "
                        "forward = NDC grid, room = cameras inside")
    p.set_defaults(func=run)


def run(args) -> int:
    from heritage_nerf.cli.progress import ProgressBar
    from heritage_nerf.training import PRESETS, RunError, train

    if not args.resume and args.preset is not None and args.preset not in PRESETS:
        raise UsageError(f"unknown preset {args.preset!r}; choose one of {', '.join(PRESETS)}")
    if args.minutes is not None and args.minutes <= 0:
        raise UsageError("--minutes must be positive")
    if args.steps is not None and args.steps <= 0:
        raise UsageError("--steps must be positive")
    if args.downscale is not None and args.downscale < 1:
        raise UsageError("--downscale must be a whole number >= 1")
    preset, downscale = args.preset or "fast", args.downscale or 1
    if not args.resume and (args.preset is None or args.downscale is None):
        preset, downscale = _auto(args)
    try:
        result = train(args.data, args.out, preset=preset, minutes=args.minutes, steps=args.steps,
                       downscale=downscale, device=args.device, resume=args.resume,
                       sink=ProgressBar(), kind=args.kind, init_from=args.init_from)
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


def _auto(args) -> tuple[str, int]:
    """Preset and downscale from the scene and this machine (training/auto.py), said on stderr."""
    from heritage_nerf.training.auto import Machine, choose_training, peek_scene

    n, w, h = peek_scene(args.data)  # SceneError (exit 2) for a path that is no scene
    try:
        machine = Machine.detect(args.device)
    except RuntimeError as e:
        raise UsageError(str(e)) from None
    c = choose_training(w, h, n, machine, preset=args.preset, downscale=args.downscale, minutes=args.minutes)
    for ch in c.choices[:2]:
        print(f"{ch.name} {ch.value}: {ch.why}", file=sys.stderr)
    return c.preset, c.downscale
