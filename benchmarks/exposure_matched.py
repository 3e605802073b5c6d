"""Held-out PSNR with each photo's exposure matched, beside the plain figure, for kept runs.

Photos of one capture are exposed one by one (7-Scenes' Kinect, a phone's auto-exposure), and a
model -- like the asset -- shows one appearance. This script reads the shipped (binary) model and
its baked asset on the held-out views of runs kept by ``real_bench.py --keep DIR`` and reports,
per scene, the plain PSNR over whole views and NeRF-W's exposure-matched PSNR (a 3 x 4 colour map
fitted on each view's left half, PSNR on its right half, beside the unmapped right half:
``eval/metrics.exposure_matched_psnr``). The gap between the two right-half figures is what
exposure costs; what is left is the model.

    .venv/bin/python benchmarks/exposure_matched.py runs/accept2/fox runs/accept3/kitchen ... [--no-write]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))
sys.path.insert(0, str(REPO / "benchmarks"))

from results import update_section  # noqa: E402


def scene_row(kept: Path) -> dict:
    """``kept``: a folder with ``run/`` and ``asset/`` -> mean figures over its held-out views."""
    from heritage_nerf.eval.run_eval import evaluate_run
    from heritage_nerf.render import evaluate_asset

    ev = evaluate_run(kept / "run", with_lpips=False)
    ea = evaluate_asset(kept / "asset", with_lpips=False)
    return {"scene": kept.name, "views": ev["views"], "steps": ev["steps"], "binary": ev["binary"], "baked": ea["baked"]}


def table(rows: list[dict]) -> str:
    lines = ["Held-out views of the kept rows' runs (`benchmarks/exposure_matched.py`): whole views as in the "
             "table above; right halves unmapped and with a 3 × 4 colour map fitted on each view's left half "
             "(NeRF-W's protocol for photos exposed one by one). The model and the asset show one appearance; "
             "the difference between the last two columns is what each photo's own exposure costs.", "",
             "| scene | steps | views | binary: whole / right / right matched | baked: whole / right / right matched |",
             "|---|---|---|---|---|"]
    for r in rows:
        cells = [f"{m['psnr']:.2f} / {m['psnr_right']:.2f} / **{m['psnr_matched']:.2f}**" for m in (r["binary"], r["baked"])]
        lines.append(f"| {r['scene']} | {r['steps']} | {r['views']} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("kept", nargs="+", type=Path, help="folders KEEP/<scene> written by real_bench.py --keep")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)
    for k in args.kept:
        if not (k / "run").is_dir() or not (k / "asset").is_dir():
            ap.error(f"{k} has no run/ and asset/ folders: give folders written by real_bench.py --keep")
    md = table([scene_row(k) for k in args.kept])
    print(md)
    if not args.no_write:
        update_section("real-exposure", md, "Real captures: exposure-matched held-out PSNR")
    return 0


if __name__ == "__main__":
    sys.exit(main())
