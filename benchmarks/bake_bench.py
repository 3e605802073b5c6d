"""Baking benchmark: the issue-3 acceptance figures for lego at 100x100 with the ``fast`` preset.

Trains a run (or takes ``--run``), evaluates its binary model on the 25 test views
(``hnerf eval --run``), bakes it (``hnerf bake``, timed), evaluates the asset with the reference
renderer (``hnerf eval --asset``) and reports the PSNR gap, the asset size against the 20 MB
budget, the visibility counts and the bake time. Writes section ``bake`` of
``benchmarks/results.md`` unless ``--no-write``.

Usage::

    .venv/bin/python benchmarks/bake_bench.py [--run RUN_DIR] [--minutes 5] [--asset-out DIR]

Without ``--run`` a fresh ``fast`` run of ``--minutes`` is trained in a temporary directory. The
asset is kept in ``--asset-out`` (default ``runs/bench-asset``) for the viewer benchmark.

Bake speed (issues 19 and 20: bake time before / after on trained runs, section ``bake-speed``)::

    .venv/bin/python benchmarks/bake_bench.py measure --scene fox --run RUN --label after --out fox-after.json
    .venv/bin/python benchmarks/bake_bench.py measure --scene fox --run RUN --label before \
        --src /path/to/worktree-of-the-old-commit/src --out fox-before.json
    .venv/bin/python benchmarks/bake_bench.py speed fox-before.json fox-after.json ...

``measure`` bakes ``RUN`` with the ``heritage_nerf`` found in ``--src`` (default this checkout's),
times every phase (wall and CPU seconds), scores the asset on the held-out split
(``hnerf eval --asset``) and the run's binary model (``hnerf eval --run``, cached in
``RUN/bench_eval.json``) and writes one JSON file; ``speed`` turns such files into the table.
Measure before and after on the same run, interleaved, so that both see the same machine.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))
sys.path.insert(0, str(REPO / "benchmarks"))

from results import update_section  # noqa: E402

BUDGET_MB = 20.0
GAP_DB = 0.5


def measure(run: Path, asset: Path, device: str) -> dict:
    from heritage_nerf.bake import bake_run
    from heritage_nerf.eval.run_eval import evaluate_run
    from heritage_nerf.render import evaluate_asset
    from heritage_nerf.training import read_run

    info = read_run(run)
    model_ev = evaluate_run(run, device=device)
    t0 = time.monotonic()
    report = bake_run(run, asset, device=device, force=True)
    bake_s = time.monotonic() - t0
    asset_ev = evaluate_asset(asset, device=device)
    man = json.loads((asset / "manifest.json").read_text())
    kinds = {"mesh": 0, "png": 0, "json": 0}
    for name, n in man["bytes"].items():
        kinds["mesh" if name.endswith((".obj", ".bin")) else "png" if name.endswith(".png") else "json"] += n
    return {"preset": info.preset, "steps": model_ev.get("steps"), "train_s": model_ev.get("train_seconds"),
            "binary": model_ev["binary"], "baked": asset_ev["baked"], "asset_mb": report.total_mb,
            "mb": {k: v / 1e6 for k, v in kinds.items()}, "counts": man["counts"], "patch": man["patch"],
            "grid": man["grid"], "pages": len(man["pages"]), "bake_s": bake_s, "timings": report.timings}


def table(r: dict, device: str) -> str:
    b, a, c = r["binary"], r["baked"], r["counts"]
    gap = b["psnr"] - a["psnr"]
    size_ok = "PASS" if r["asset_mb"] <= BUDGET_MB else "FAIL"
    gap_ok = "PASS" if abs(gap) <= GAP_DB else "FAIL"
    phases = ", ".join(f"{k} {v:.0f} s" for k, v in r["timings"].items())
    return "\n".join([
        f"lego 100×100, `{r['preset']}` preset ({r['grid']}³ grid, patch {r['patch']}), {r['steps']} steps "
        f"({r['train_s']:.0f} s of training), {device}, {os.cpu_count()} cores. "
        "Command: `.venv/bin/python benchmarks/bake_bench.py`.",
        "",
        "| model | PSNR | SSIM | LPIPS |",
        "|---|---|---|---|",
        f"| binary model (`hnerf eval --run`) | {b['psnr']:.2f} | {b['ssim']:.3f} | {b['lpips']:.3f} |",
        f"| baked asset (`hnerf eval --asset`) | {a['psnr']:.2f} | {a['ssim']:.3f} | {a['lpips']:.3f} |",
        "",
        f"- PSNR gap (binary − baked): {gap:+.3f} dB (target ≤ {GAP_DB} dB): {gap_ok}",
        f"- asset size: {r['asset_mb']:.2f} MB (mesh {r['mb']['mesh']:.2f}, PNG {r['mb']['png']:.2f}, "
        f"JSON {r['mb']['json']:.2f}; {r['pages']} page(s)) (target ≤ {BUDGET_MB:g} MB): {size_ok}",
        f"- quads: {c['candidates']:,} candidates, {c['hit']:,} hit, {c['kept']:,} kept "
        f"({c['views']} cameras of which {c['extra_views']} on a sphere, {c['rays']:,} rays); "
        f"{c['occupied_texels']:,} occupied texels",
        f"- bake time: {r['bake_s']:.0f} s ({phases})",
    ])


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] in ("measure", "speed"):
        from bake_speed import main as speed_main

        return speed_main(sys.argv[1:])
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", help="an existing run to bake (default: train a fresh one)")
    ap.add_argument("--minutes", type=float, default=5.0, help="training budget of the fresh run (default 5)")
    ap.add_argument("--preset", default="fast")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--asset-out", default=str(REPO / "runs" / "bench-asset"), help="where the asset is kept")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args()
    asset = Path(args.asset_out)
    with tempfile.TemporaryDirectory() as tmp:
        if args.run:
            run = Path(args.run)
        else:
            from heritage_nerf.training import train

            run = Path(tmp) / "run"
            train(REPO / "samples" / "lego_100", run, preset=args.preset, minutes=args.minutes, device=args.device)
        r = measure(run, asset, args.device)
    md = table(r, args.device)
    print(md)
    print(json.dumps({k: v for k, v in r.items() if k != "timings"}, default=str))
    if not args.no_write:
        update_section("bake", md, title="Baking: lego at 100×100")
    return 0


if __name__ == "__main__":
    sys.exit(main())
