"""Training benchmark: lego with the ``fast`` preset under fixed wall-clock budgets.

For each budget, a fresh process trains (``heritage_nerf.training.train``), evaluates the binary
(shipped) and continuous models on the 25 test views (PSNR / SSIM / LPIPS-Alex), and reports steps
per second and its own peak resident memory. Results go to ``benchmarks/results.md`` (section
``train``) and are printed.

Usage::

    .venv/bin/python benchmarks/train_bench.py [--minutes 2,5,10] [--size 100] [--device cpu]

``--size 100`` is lego at 100x100 (the bundled sample, identical to the shared lego at downscale 8);
``--size 200`` uses the shared lego at downscale 4 (skipped when ../shared is absent).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))
sys.path.insert(0, str(REPO / "benchmarks"))

from results import update_section  # noqa: E402


def scene_for(size: int) -> tuple[str, int]:
    if size == 100:
        return str(REPO / "samples" / "lego_100"), 1
    shared = Path(os.environ.get("HNERF_SHARED", REPO.parent / "shared")) / "datasets" / "nerf_synthetic" / "lego"
    if not shared.is_dir():
        raise SystemExit(f"lego at {size}px needs {shared}")
    return str(shared), 800 // size


def one(minutes: float, size: int, device: str, preset: str) -> dict:
    """Train + evaluate once in this process; returns the row."""
    from heritage_nerf.eval.run_eval import evaluate_run
    from heritage_nerf.training import train

    data, ds = scene_for(size)
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        t0 = time.time()
        res = train(data, run, preset=preset, minutes=minutes, downscale=ds, device=device)
        wall = time.time() - t0
        ev = evaluate_run(run, device=device)
    rss_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 ** 2
    return {"minutes": minutes, "size": size, "steps": res["step"], "train_s": res["elapsed"], "wall_s": wall,
            "steps_per_s": res["step"] / res["elapsed"], "peak_gb": rss_gb,
            "binary": ev["binary"], "continuous": ev["continuous"]}


def table(rows: list[dict], device: str) -> str:
    cpu = platform.processor() or platform.machine()
    lines = [f"lego, `fast` preset, {device} ({os.cpu_count()} cores, {cpu}); 25 test views. "
             "Command: `.venv/bin/python benchmarks/train_bench.py`.", "",
             "| size | budget | steps | steps/s | binary PSNR | SSIM | LPIPS | continuous PSNR | peak mem |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        b, c = r["binary"], r["continuous"]
        lines.append(f"| {r['size']}×{r['size']} | {r['minutes']:g} min | {r['steps']} | "
                     f"{r['steps_per_s']:.1f} | {b['psnr']:.2f} | "
                     f"{b['ssim']:.3f} | {b['lpips']:.3f} | {c['psnr']:.2f} | {r['peak_gb']:.2f} GB |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", default="2,5,10")
    ap.add_argument("--size", type=int, default=100)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--preset", default="fast")
    ap.add_argument("--one", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args()
    if args.one is not None:
        print(json.dumps(one(args.one, args.size, args.device, args.preset)))
        return 0
    rows = []
    for m in [float(x) for x in args.minutes.split(",")]:
        # a fresh process per budget: clean peak-memory figure, no warm caches between rows
        out = subprocess.run([sys.executable, __file__, "--one", str(m), "--size", str(args.size),
                              "--device", args.device, "--preset", args.preset],
                             capture_output=True, text=True)
        if out.returncode != 0:
            print(out.stderr, file=sys.stderr)
            return out.returncode
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        print(json.dumps(rows[-1]), flush=True)
    md = table(rows, args.device)
    print(md)
    if not args.no_write:
        update_section(f"train-{args.size}", md, title=f"Training: lego at {args.size}×{args.size}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
