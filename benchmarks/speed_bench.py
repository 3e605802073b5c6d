"""Training speed before / after: steps per second and hits per ray, on the same machine in one run.

The baseline commit is checked out into a temporary ``git worktree``; each configuration (the
baseline, this tree with its defaults, this tree with the options named in ``--variant``) trains
lego at 100x100 (``samples/lego_100``) for a fixed number of steps with the ``fast`` preset
schedule, in a fresh process per run, ``--runs`` times in interleaved order; a row is the median
of its runs. Every run also times a fixed reference workload (a float32 matmul loop) in its own
process, so tables from different days or machines compare as ratios (``steps/s x ref s``).

Usage::

    .venv/bin/python benchmarks/speed_bench.py [--steps 600] [--runs 3] [--baseline 5c3677e]
        [--variant terminate_rays=true] [--eval] [--no-write] [--dry-run]

``--eval`` adds the test PSNR (25 views) of the binary and continuous models of each run: with
an equal number of steps, options that drop work must not cost quality. Results go to
``benchmarks/results.md`` (section ``speed``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BASELINE = "5c3677e"


def reference_workload() -> float:
    """Seconds for a fixed CPU workload (512 products of 512x512 float32 matrices, torch's own
    thread count): the yardstick that makes rows of different days comparable."""
    import torch

    g = torch.Generator().manual_seed(0)
    a = torch.randn(512, 512, generator=g)
    b = torch.randn(512, 512, generator=g)
    (a @ b).sum()  # warm up the BLAS
    t0 = time.perf_counter()
    for _ in range(512):
        a = torch.tanh(a @ b * 0.05)
    float(a.sum())
    return time.perf_counter() - t0


def one(tree: str, steps: int, overrides: dict, evaluate: bool, minutes: float | None = None) -> dict:
    """Train (and optionally evaluate) once with the package of ``tree``; returns the row.
    ``minutes``: a wall-clock budget for the schedule instead of ``steps``."""
    sys.path.insert(0, str(Path(tree) / "src"))
    from heritage_nerf.training import train

    ref_s = reference_workload()
    hits, rays = [], []

    def sink(e):
        if hasattr(e, "hits_per_ray") and getattr(e, "rays", 0):
            hits.append(float(e.hits_per_ray))
            rays.append(int(e.rays))

    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        budget = {"minutes": minutes} if minutes else {"steps": steps}
        res = train(str(REPO / "samples" / "lego_100"), run, preset="fast", device="cpu", sink=sink,
                    overrides=dict(overrides), **budget)
        row = {"steps": res["step"], "train_s": res["elapsed"], "steps_per_s": res["step"] / res["elapsed"],
               "hits_per_ray": statistics.fmean(hits) if hits else float("nan"),
               "rays": statistics.fmean(rays) if rays else float("nan"), "ref_s": ref_s}
        if evaluate:
            from heritage_nerf.eval.run_eval import evaluate_run

            t0 = time.perf_counter()
            ev = evaluate_run(run, device="cpu")
            row["eval_s"] = time.perf_counter() - t0
            row["binary_psnr"] = ev["binary"]["psnr"]
            row["continuous_psnr"] = ev["continuous"]["psnr"]
    return row


def _parse_variant(text: str) -> dict:
    """``a=1,b=true`` -> ``{"a": 1, "b": True}`` (JSON values)."""
    out = {}
    for part in filter(None, text.split(",")):
        k, v = part.split("=", 1)
        out[k.strip()] = json.loads(v)
    return out


def _worktree(commit: str, where: Path) -> Path:
    path = where / f"baseline-{commit}"
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(path), commit],
                   check=True, capture_output=True, text=True)
    return path


def table(rows: list[dict], args, baseline_label: str) -> str:
    cpu = platform.processor() or platform.machine()
    base = next((r for r in rows if r["name"] == baseline_label), rows[0])
    budget = f"{args.minutes:g} minutes" if args.minutes else f"{args.steps} steps"
    flag = f"--minutes {args.minutes:g}" if args.minutes else f"--steps {args.steps}"
    lines = [f"lego 100×100 (`samples/lego_100`), `fast` preset schedule over {budget}, CPU "
             f"({os.cpu_count()} cores, {cpu}); each row the median of {args.runs} runs (fresh processes, "
             f"interleaved). Command: `.venv/bin/python benchmarks/speed_bench.py {flag} "
             f"--runs {args.runs}{' --eval' if args.eval else ''}"
             + "".join(f" --variant {v}" for v in args.variant) + "`.", "",
             "| configuration | steps | steps/s | × baseline | hits/ray | rays/step | reference workload s | "
             "steps/s × ref s |" + (" binary PSNR | continuous PSNR | eval s |" if args.eval else ""),
             "|---|---|---|---|---|---|---|---|" + ("---|---|---|" if args.eval else "")]
    for r in rows:
        line = (f"| {r['name']} | {r['steps']:.0f} | {r['steps_per_s']:.2f} | {r['steps_per_s'] / base['steps_per_s']:.2f} | "
                f"{r['hits_per_ray']:.2f} | {r['rays']:.0f} | {r['ref_s']:.2f} | {r['steps_per_s'] * r['ref_s']:.2f} |")
        if args.eval:
            line += f" {r['binary_psnr']:.2f} | {r['continuous_psnr']:.2f} | {r['eval_s']:.1f} |"
        lines.append(line)
    lines += ["", "hits/ray and rays/step: means over the logged steps (every 25th) of the whole schedule "
              "(carving at 32³ included). The reference workload is timed in each run's own process; "
              "its column is the median too."
              + (" eval s: `evaluate_run` of the 25 test views (both models, PSNR / SSIM / LPIPS)." if args.eval else "")]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--minutes", type=float, default=None,
                    help="a wall-clock budget per run instead of --steps (equal-time comparison)")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--baseline", default=BASELINE, help="commit to compare against (a temporary worktree)")
    ap.add_argument("--variant", action="append", default=[],
                    help="extra rows of this tree with TrainConfig overrides, e.g. terminate_rays=true")
    ap.add_argument("--eval", action="store_true", help="also the test PSNR of every run")
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument("--dry-run", action="store_true", help="show the plan and time the reference workload only")
    ap.add_argument("--one", nargs=3, metavar=("TREE", "STEPS", "OVERRIDES"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        tree, steps, over = args.one
        print(json.dumps(one(tree, int(steps), json.loads(over), args.eval, args.minutes)))
        return 0
    baseline_label = f"before ({args.baseline})"
    configs = [(baseline_label, None, {}), ("after (defaults)", REPO, {})]
    configs += [(f"after, {v}", REPO, _parse_variant(v)) for v in args.variant]
    if args.dry_run:
        for name, tree, over in configs:
            print(f"{name}: tree {tree or 'worktree of ' + args.baseline}, overrides {over}")
        print(f"reference workload: {reference_workload():.2f} s")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        base_tree = _worktree(args.baseline, Path(tmp))
        try:
            runs: dict[str, list[dict]] = {name: [] for name, _, _ in configs}
            for i in range(args.runs):
                for name, tree, over in configs:
                    cmd = [sys.executable, __file__, "--one", str(tree or base_tree), str(args.steps), json.dumps(over)]
                    if args.eval:
                        cmd.append("--eval")
                    if args.minutes:
                        cmd += ["--minutes", str(args.minutes)]
                    env = {**os.environ, "PYTHONPATH": str(Path(tree or base_tree) / "src")}
                    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
                    if out.returncode != 0:
                        print(out.stderr, file=sys.stderr)
                        return out.returncode
                    row = json.loads(out.stdout.strip().splitlines()[-1])
                    runs[name].append(row)
                    print(json.dumps({"name": name, "run": i, **row}), flush=True)
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(base_tree)],
                           capture_output=True)
    rows = []
    for name, _, _ in configs:
        rs = runs[name]
        row = {"name": name, **{k: statistics.median(r[k] for r in rs) for k in rs[0]}}
        rows.append(row)
    md = table(rows, args, baseline_label)
    print(md)
    if not args.no_write:
        sys.path.insert(0, str(REPO / "benchmarks"))
        from results import update_section

        name = f"speed-{args.minutes:g}min" if args.minutes else "speed"
        title = "Training speed: before / after (issue 14)" + (f", {args.minutes:g}-minute budget" if args.minutes else "")
        update_section(name, md, title=title)
    return 0


if __name__ == "__main__":
    sys.exit(main())
