"""Screening runs for the real-capture work: one scene, one set of overrides, side by side.

Trains the ``fast`` preset on a scene of ``real_bench.py`` with extra settings, evaluates the
binary model and the baked asset on the held-out views, and appends one JSON line to
``runs/screen/log.jsonl`` (figure: ``runs/screen/<scene>-<tag>.png``). Screen with ``--steps``
(what a run alone reaches in the minutes you mean): a step budget makes the result independent
of the machine's load, so two screens can share the cores (``--threads 1`` each). Acceptance
figures come from ``real_bench.py`` alone on the machine, never from here.

Usage::

    .venv/bin/python benchmarks/real_screen.py fox --tag whole --steps 2400 --threads 1 \\
        --set model.shell=0.25 distortion_weight=0.0
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))


def parse_sets(items: list[str]) -> dict:
    """``["a=1", "model.b=[2,3]", "c=x"]`` -> ``{"a": 1, "model": {"b": [2, 3]}, "c": "x"}``
    (values are JSON where they parse, strings otherwise)."""
    out: dict = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep:
            raise SystemExit(f"--set {item!r}: expected KEY=VALUE")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        if key.startswith("model."):
            out.setdefault("model", {})[key[6:]] = value
        else:
            out[key] = value
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("--tag", required=True)
    ap.add_argument("--steps", type=int)
    ap.add_argument("--minutes", type=float)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--kind", help="override the scene's kind")
    ap.add_argument("--data", help="a copy of the scene to train on instead (an edited transforms.json)")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    if (args.steps is None) == (args.minutes is None):
        raise SystemExit("give exactly one of --steps and --minutes")
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    import os

    import real_bench

    # the run and its asset stay in runs/screen/<tag>/<scene> (to look at, re-bake, compare)
    os.environ["HNERF_BENCH_KEEP"] = str(REPO / "runs" / "screen" / args.tag)

    t0 = time.time()
    row = real_bench.one(args.scene, args.minutes, "cpu", overrides=parse_sets(args.set), steps=args.steps,
                         tag=args.tag, kind=args.kind, data_dir=args.data)
    row["wall_s"] = time.time() - t0
    row["threads"] = torch.get_num_threads()
    log = REPO / "runs" / "screen" / "log.jsonl"
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("a") as f:
        f.write(json.dumps(row) + "\n")
    held = ", ".join(f"{h['stage']}: {h['continuous'] or 0:.2f}/{h['binary']:.2f}" for h in row["held_out"])
    print(f"{args.scene} {args.tag}: steps {row['steps']}, binary {row['binary']['psnr']:.2f}, "
          f"baked {row['baked']['psnr']:.2f}, continuous {row['continuous']['psnr']:.2f}, "
          f"{row['asset_mb']:.1f} MB, held [{held}], train psnr {row.get('train_psnr', float('nan')):.2f}, "
          f"{row['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
