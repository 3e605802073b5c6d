"""``hnerf eval``: PSNR / SSIM / LPIPS of a run on a split."""

from __future__ import annotations

import json
import sys

from heritage_nerf.cli.main import UsageError


def register(sub) -> None:
    p = sub.add_parser("eval", help="evaluate a run (PSNR, SSIM, LPIPS)",
                       description="Evaluate the continuous and binary models of a run, or a baked "
                                   "asset, on a split.")
    p.add_argument("--run", help="run directory")
    p.add_argument("--asset", help="baked asset directory (see hnerf bake) instead of a run")
    p.add_argument("--data", help="scene directory (default: the run's)")
    p.add_argument("--split", default="test", help="split to evaluate (default: test)")
    p.add_argument("--downscale", type=int, help="downscale at load time (default: the run's)")
    p.add_argument("--device", default="auto", help="auto | cpu | cuda")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args) -> int:
    from tqdm import tqdm

    from heritage_nerf.training import RunError

    if bool(args.run) == bool(args.asset):
        raise UsageError("give exactly one of --run RUN_DIR or --asset ASSET_DIR")
    if args.asset:
        from heritage_nerf.cli.eval_asset import run_asset

        return run_asset(args)
    bar = tqdm(total=0, desc="eval", unit="view", file=sys.stderr, leave=False, disable=None)

    def progress(done, total):
        bar.total = total
        bar.update(done - bar.n)

    from heritage_nerf.eval.run_eval import evaluate_run

    try:
        res = evaluate_run(args.run, data=args.data, split=args.split, downscale=args.downscale,
                           device=args.device, progress=progress)
    except RunError as e:
        raise UsageError(str(e))
    finally:
        bar.close()
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"{res['data']} [{res['split']}, {res['views']} views]")
    keys = [k for k in ("psnr", "ssim", "lpips", "depth_rmse") if k in res["binary"]]
    print(f"{'model':<12}" + "".join(f"{k:>12}" for k in keys))
    for name in ("continuous", "binary"):
        print(f"{name:<12}" + "".join(f"{res[name][k]:>12.4f}" for k in keys))
    print(f"training: {res['train_seconds']:.0f} s, {res['steps']} steps")
    return 0
