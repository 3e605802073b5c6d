"""GPU benchmark (issue 14): full-resolution lego, the ``quality`` preset, on one CUDA device.

For each budget (default 2, 5, 10 minutes) a fresh process trains lego at 800x800
(``../shared/datasets/nerf_synthetic/lego``, downscale 1) with the ``quality`` preset (128³ grid,
17×17 texels per quad), evaluates the binary (shipped) model on the test views, bakes the asset
and evaluates it with the reference renderer, and records steps per second and the peak GPU
memory (``torch.cuda.max_memory_allocated``). Results go to ``benchmarks/results.md`` (section
``gpu``) and are printed.

Usage::

    .venv/bin/python benchmarks/gpu_bench.py [--minutes 2,5,10] [--downscale 1] [--max-views N]
        [--no-write] [--dry-run]

``--dry-run`` checks the arguments, the dataset and the plan, and runs without a GPU (nothing is
trained). On CUDA the trainer runs its plain-torch paths (the compiled fast paths are CPU-only).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))
sys.path.insert(0, str(REPO / "benchmarks"))


def dataset() -> Path:
    return Path(os.environ.get("HNERF_SHARED", REPO.parent / "shared")) / "datasets" / "nerf_synthetic" / "lego"


def one(minutes: float, downscale: int, max_views: int | None) -> dict:
    """Train, evaluate, bake and evaluate the asset once on ``cuda``; returns the row."""
    import torch

    from heritage_nerf.bake import bake_run
    from heritage_nerf.eval.run_eval import evaluate_run
    from heritage_nerf.render import evaluate_asset
    from heritage_nerf.training import train

    dev = torch.device("cuda")
    torch.cuda.reset_peak_memory_stats(dev)
    with tempfile.TemporaryDirectory() as tmp:
        run, asset = Path(tmp) / "run", Path(tmp) / "asset"
        t0 = time.time()
        res = train(str(dataset()), run, preset="quality", minutes=minutes, downscale=downscale, device="cuda")
        wall = time.time() - t0
        train_peak = torch.cuda.max_memory_allocated(dev) / 1024 ** 3
        ev = evaluate_run(run, device="cuda", max_views=max_views)
        report = bake_run(run, asset, device="cuda")
        baked = evaluate_asset(asset, device="cuda", max_views=max_views)
    return {"minutes": minutes, "steps": res["step"], "train_s": res["elapsed"], "wall_s": wall,
            "steps_per_s": res["step"] / res["elapsed"], "train_peak_gb": train_peak,
            "peak_gb": torch.cuda.max_memory_allocated(dev) / 1024 ** 3,
            "binary": ev["binary"], "continuous": ev["continuous"], "baked": baked["baked"],
            "asset_mb": report.total_mb, "gpu": torch.cuda.get_device_name(dev)}


def table(rows: list[dict], args) -> str:
    gpu = rows[0]["gpu"] if rows else "?"
    lines = [f"lego at {800 // args.downscale}×{800 // args.downscale} (nerf_synthetic, downscale {args.downscale}), "
             f"`quality` preset (128³, 17×17 texels), {gpu}"
             + (f", first {args.max_views} test views" if args.max_views else ", all test views")
             + ". Command: `.venv/bin/python benchmarks/gpu_bench.py`.", "",
             "| budget | steps | steps/s | binary PSNR | SSIM | LPIPS | baked PSNR | continuous PSNR | asset MB | "
             "peak GPU mem (train / all) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        b, c, k = r["binary"], r["continuous"], r["baked"]
        lines.append(f"| {r['minutes']:g} min | {r['steps']} | {r['steps_per_s']:.1f} | {b['psnr']:.2f} | "
                     f"{b['ssim']:.3f} | {b['lpips']:.3f} | {k['psnr']:.2f} | {c['psnr']:.2f} | "
                     f"{r['asset_mb']:.1f} | {r['train_peak_gb']:.2f} / {r['peak_gb']:.2f} GB |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", default="2,5,10", help="comma-separated training budgets")
    ap.add_argument("--downscale", type=int, default=1, help="1 = the full 800x800 images")
    ap.add_argument("--max-views", type=int, default=None, help="evaluate only the first N test views")
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument("--dry-run", action="store_true", help="check arguments, dataset and plan; train nothing")
    ap.add_argument("--one", type=float, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    budgets = [float(x) for x in args.minutes.split(",") if x.strip()]
    if not budgets or any(m <= 0 for m in budgets):
        ap.error("--minutes needs positive budgets, e.g. 2,5,10")
    if args.downscale < 1:
        ap.error("--downscale must be >= 1")
    data = dataset()
    if args.dry_run:
        import torch

        have = (data / "transforms_train.json").is_file()
        print(f"dataset: {data} ({'found' if have else 'MISSING'})")
        print(f"budgets: {budgets} min, downscale {args.downscale}, preset quality")
        print(f"cuda available: {torch.cuda.is_available()}")
        return 0 if have else 2
    if args.one is not None:
        print(json.dumps(one(args.one, args.downscale, args.max_views)))
        return 0
    import torch

    if not torch.cuda.is_available():
        print("gpu_bench needs a CUDA device (try --dry-run)", file=sys.stderr)
        return 2
    if not (data / "transforms_train.json").is_file():
        print(f"lego not found at {data}", file=sys.stderr)
        return 2
    rows = []
    for m in budgets:
        # a fresh process per budget: clean peak-memory figures, no warm caches between rows
        cmd = [sys.executable, __file__, "--one", str(m), "--downscale", str(args.downscale)]
        if args.max_views:
            cmd += ["--max-views", str(args.max_views)]
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode != 0:
            print(out.stderr, file=sys.stderr)
            return out.returncode
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        print(json.dumps(rows[-1]), flush=True)
    md = table(rows, args)
    print(md)
    if not args.no_write:
        from results import update_section

        update_section("gpu", md, title="GPU: lego 800×800, quality preset")
    return 0


if __name__ == "__main__":
    sys.exit(main())
