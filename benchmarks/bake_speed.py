"""Bake speed before / after on trained runs: the ``measure`` and ``speed`` commands of
benchmarks/bake_bench.py (see its docstring). Writes section ``bake-speed`` of results.md."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TITLE = "Bake speed: before / after (issues 19 and 20)"


def _git_head(path: Path) -> str:
    try:
        return subprocess.run(["git", "-C", str(path), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"


def measure(args) -> dict:
    src = Path(args.src).resolve()
    sys.path.insert(0, str(src))  # before any heritage_nerf import: the code under test
    import torch

    import heritage_nerf
    from heritage_nerf.bake import bake_run
    from heritage_nerf.eval.run_eval import evaluate_run
    from heritage_nerf.render import evaluate_asset
    from heritage_nerf.training import load_model, read_run

    assert Path(heritage_nerf.__file__).resolve().is_relative_to(src), heritage_nerf.__file__
    run = Path(args.run)
    info = read_run(run)
    cache = run / "bench_eval.json"
    if cache.is_file():
        binary = json.loads(cache.read_text())
    else:
        binary = evaluate_run(run, device=args.device)
        cache.write_text(json.dumps(binary))
    model, _, meta, _ = load_model(run, "cpu")
    load0 = os.getloadavg()
    t0, c0 = time.monotonic(), time.process_time()
    report = bake_run(run, args.asset_out, device=args.device, force=True)
    wall, cpu = time.monotonic() - t0, time.process_time() - c0
    load1 = os.getloadavg()
    baked = evaluate_asset(args.asset_out, device=args.device)
    man = json.loads((Path(args.asset_out) / "manifest.json").read_text())
    return {
        "scene": args.scene, "label": args.label, "commit": _git_head(src), "src": str(src),
        "run": str(run.resolve()), "preset": info.preset, "downscale": info.downscale,
        "space": model.space.kind, "grid": model.res, "steps": binary.get("steps"),
        "train_s": binary.get("train_seconds"), "binary": binary["binary"], "baked": baked["baked"],
        "views_eval": baked.get("views"), "bake_wall_s": wall, "bake_cpu_s": cpu,
        "timings": report.timings, "cpu": getattr(report, "cpu", {}),
        "visibility": getattr(report, "visibility", {}), "counts": man["counts"], "mb": report.total_mb,
        "load": [load0[0], load1[0]], "nice": os.nice(0), "threads": torch.get_num_threads(),
        "cores": os.cpu_count(), "when": time.strftime("%Y-%m-%d %H:%M"),
    }


def _row(r: dict) -> str:
    t, c = r["timings"], r["counts"]
    write = t.get("encode", 0.0) + t.get("write", 0.0)
    gap = r["binary"]["psnr"] - r["baked"]["psnr"]
    pruned = (f"{c['pruned_unseen']:,} / {c['pruned_small']:,}" if "pruned_small" in c else "–")
    cpu = r["bake_cpu_s"]
    return (f"| {r['label']} (`{r['commit']}`) | {t['visibility']:.0f} | {t['textures']:.0f} | {write:.0f} | "
            f"{r['bake_wall_s']:.0f} | {cpu:.0f} | {c['rays'] / 1e6:.2f} M | {c['kept']:,} | {pruned} | "
            f"{r['baked']['psnr']:.2f} | {r['binary']['psnr']:.2f} | {gap:+.2f} | "
            f"{cpu / (r['cores'] * r['train_s']) * 100:.0f} % | {r['load'][0]:.1f}–{r['load'][1]:.1f} |")


def speed(paths: list[str], notes: str | None, write: bool) -> str:
    rs = [json.loads(Path(p).read_text()) for p in paths]
    out = []
    scenes = list(dict.fromkeys(r["scene"] for r in rs))
    for sc in scenes:
        group = sorted((r for r in rs if r["scene"] == sc), key=lambda r: r["label"] != "before")
        g = group[0]
        out += [f"**{sc}**: `{g['preset']}` preset, downscale {g['downscale']}, {g['space']} space "
                f"({g['grid']}³ grid), {g['steps']} training steps in {g['train_s']:.0f} s; "
                f"{g['views_eval']} held-out views.", "",
                "| code | visibility s | textures s | write s | total s | CPU s | rays | kept quads | "
                "pruned unseen / small | baked PSNR | binary PSNR | gap | CPU / (cores × training) | load |",
                "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        out += [_row(r) for r in group] + [""]
    md = "\n".join(out)
    if notes:
        md += "\n" + Path(notes).read_text()
    if write:
        sys.path.insert(0, str(REPO / "benchmarks"))
        from results import update_section

        update_section("bake-speed", md, title=TITLE)
    return md


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="bake_bench.py", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("measure", help="bake and score one run with one version of the code")
    m.add_argument("--scene", required=True)
    m.add_argument("--run", required=True)
    m.add_argument("--label", required=True, help="before | after (the table's row)")
    m.add_argument("--src", default=str(REPO / "src"), help="the heritage_nerf sources to bake with")
    m.add_argument("--asset-out", required=True)
    m.add_argument("--out", required=True, help="JSON file to write")
    m.add_argument("--device", default="cpu")
    s = sub.add_parser("speed", help="write the bake-speed section from measure files")
    s.add_argument("files", nargs="+")
    s.add_argument("--notes", help="a markdown file appended below the tables")
    s.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    if args.cmd == "measure":
        r = measure(args)
        Path(args.out).write_text(json.dumps(r, indent=1))
        print(json.dumps({k: r[k] for k in ("scene", "label", "bake_wall_s", "bake_cpu_s", "timings", "baked")}))
    else:
        print(speed(args.files, args.notes, not args.no_write))
    return 0
