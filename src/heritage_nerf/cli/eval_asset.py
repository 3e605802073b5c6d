"""``hnerf eval --asset``: PSNR / SSIM / LPIPS of a baked asset (its reference render) on a split.

Wired into the ``eval`` subcommand: ``run_asset(args)`` reads ``args.asset``, ``args.data``,
``args.split``, ``args.downscale``, ``args.json`` and ``args.device``.
"""

from __future__ import annotations

import json
import sys

from heritage_nerf.cli.main import UsageError


def run_asset(args) -> int:
    from tqdm import tqdm

    from heritage_nerf.bake.manifest import AssetError
    from heritage_nerf.render.evaluate import evaluate_asset
    from heritage_nerf.training import RunError

    if not getattr(args, "asset", None):
        raise UsageError("give --asset ASSET_DIR")
    bar = tqdm(total=0, desc="eval", unit="view", file=sys.stderr, leave=False, disable=None)

    def progress(done, total):
        bar.total = total
        bar.update(done - bar.n)

    try:
        res = evaluate_asset(args.asset, data=getattr(args, "data", None), split=getattr(args, "split", None) or "test",
                             downscale=getattr(args, "downscale", None), device=getattr(args, "device", None) or "auto",
                             progress=progress)
    except (AssetError, RunError) as e:
        raise UsageError(str(e))
    finally:
        bar.close()
    if getattr(args, "json", False):
        print(json.dumps(res))
        return 0
    print(f"{args.asset} on {res['data']} [{res['split']}, {res['views']} views]")
    keys = [k for k in ("psnr", "ssim", "lpips") if k in res["baked"]]
    print(f"{'model':<12}" + "".join(f"{k:>12}" for k in keys))
    print(f"{'baked':<12}" + "".join(f"{res['baked'][k]:>12.4f}" for k in keys))
    c = res["counts"]
    print(f"asset: {res['asset_mb']:.2f} MB, {c.get('kept', '?')} quads")
    return 0
