"""The method's own evaluation, reproduced: 10-view local regions of an RGB-D room, 3 views held out.

The paper this project follows reports, on three ScanNet scenes (10 images of a local region
each, 3 held out, 484x648, depth maps as extra supervision), PSNR 31.68 / SSIM 0.956 / LPIPS
0.194 against NeRF's 29.51 / 0.914 / 0.342, and about 20 % less training time than NeRF. This
script runs that protocol on the RGB-D data we have (three regions of the shared 7-Scenes
kitchen, see benchmarks/paper_data.py) for

- ours with sensor depth, ours without depth, ours with SfM sparse depth (``hnerf process`` on
  the 10 colour images alone: COLMAP poses, no sensor data);
- nerfstudio's ``vanilla-nerf`` (the paper's NeRF baseline) and ``nerfacto`` (what practitioners
  use), from their own package in a virtual environment of their own (benchmarks/peers);

all on the same pixels, the same wall-clock training budget and heritage-nerf's metric code, and
writes Tables 1-3 and a PSNR-against-time plot into ``benchmarks/results.md`` (section
``paper``; figure ``benchmarks/figures/paper_psnr_time.png``). Each (region, system) result is
kept in ``benchmarks/paper_results.json``, so a rerun of some cells rebuilds the tables from all.

Usage::

    .venv/bin/python benchmarks/paper_tables.py [--minutes 3] [--regions kitchen-a,...]
                                               [--systems ours-depth,...,nerfacto] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HERE = REPO / "benchmarks"
sys.path.insert(0, str(REPO / "src"))
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE / "peers"))

import paper_data  # noqa: E402
import paper_report  # noqa: E402

DOWNSCALE = 4  # 640x480 -> 160x120: the paper's 484x648 costs ~16x the render time of the peers here
SNAPSHOT_S = 10.0  # ours-depth on CURVE_REGION is copied every this many training seconds (the plot)
LADDER_S = (15.0, 30.0, 60.0, 120.0)  # budgets of the time-to-quality runs (Table 3)
CURVE_REGION = "kitchen-a"  # the peers render at extra times on this region only (for the plot)
OURS = {  # system -> (scene folder of the region, training overrides)
    "ours-depth": ("sensor", {}),
    "ours-nodepth": ("sensor", {"depth_weight": 0.0}),
    "ours-sfm": ("sfm", {}),
}
PEERS = ("vanilla-nerf", "nerfacto")
TTQ = "ours-ttq"  # time to quality: needs the NeRF baseline's row of the same region first
SYSTEMS = (*PEERS, *OURS, TTQ)


# ---------------------------------------------------------------------------------------- ours
def run_ours(scene_dir: Path, work: Path, minutes: float, overrides: dict, preset: str = "fast",
             steps: int | None = None, snapshot_s: float | None = SNAPSHOT_S, with_lpips: bool = True) -> dict:
    """Train our model on a region (kind room, wall-clock budget), evaluate it and its snapshots.

    Returns the cell's row: final binary / continuous metrics, depth RMSE in metres (scenes with
    sensor depth), ``curve`` ``[(train seconds, binary PSNR, continuous PSNR)]`` (snapshots every
    ``snapshot_s`` training seconds; None: the final point only -- each snapshot costs a render of
    every held-out view), steps, time."""
    from heritage_nerf.eval.run_eval import evaluate_run
    from heritage_nerf.training import events as ev
    from heritage_nerf.training import train

    run, snaps = work / "run", work / "snapshots"
    shutil.rmtree(work, ignore_errors=True)
    snaps.mkdir(parents=True)

    def sink(e) -> None:  # called inside the trainer's checkpoint save: not training time
        if isinstance(e, ev.CheckpointSaved):
            shutil.copytree(run, snaps / f"{e.step:07d}")

    every = snapshot_s / 60.0 if snapshot_s else 1e9
    res = train(scene_dir, run, preset=preset, minutes=minutes, steps=steps, downscale=DOWNSCALE, device="cpu",
                kind="room", sink=sink, overrides={**overrides, "checkpoint_minutes": every})
    final = evaluate_run(run, device="cpu", with_lpips=with_lpips)
    curve = []
    for snap in sorted(snaps.iterdir()):
        e = evaluate_run(snap, device="cpu", with_lpips=False)
        curve.append((e["train_seconds"], e["binary"]["psnr"], e["continuous"]["psnr"]))
    curve.append((final["train_seconds"], final["binary"]["psnr"], final["continuous"]["psnr"]))
    curve = sorted({round(t, 3): (t, b, c) for t, b, c in curve}.values())
    metres = 1.0 / json.loads((scene_dir / "transforms.json").read_text()).get("depth_scale", float("nan"))
    row = {"psnr": final["binary"]["psnr"], "ssim": final["binary"]["ssim"], "lpips": final["binary"].get("lpips"),
           "continuous_psnr": final["continuous"]["psnr"], "steps": res["step"], "train_s": res["elapsed"],
           "curve": curve, "views": final["views"]}
    if "depth_rmse" in final["binary"]:
        row["depth_rmse_m"] = final["binary"]["depth_rmse"] * metres
    shutil.rmtree(snaps, ignore_errors=True)
    return row


def run_ladder(scene_dir: Path, work: Path, target: float, budgets_s=LADDER_S, preset: str = "fast",
               steps: int | None = None) -> dict:
    """Time to quality: whole runs of ours (sensor depth) with growing budgets until one's binary
    model reaches ``target`` PSNR. A snapshot mid-run would understate a short run (its schedule is
    set by its full budget: the binary model trains only in the later stages), so each budget is a
    run of its own. Returns ``{"ladder": [(budget s, binary PSNR, train s)], "reached_s"}``."""
    ladder, reached = [], None
    for b in budgets_s:
        r = run_ours(scene_dir, work / f"b{b:g}", b / 60.0, {}, preset=preset, steps=steps, snapshot_s=None,
                     with_lpips=False)
        ladder.append((b, r["psnr"], r["train_s"]))
        if r["psnr"] >= target:
            reached = r["train_s"]
            break
    return {"ladder": ladder, "reached_s": reached, "target": target}


# --------------------------------------------------------------------------------------- peers
def run_peer(method: str, ns_scene: Path, sensor: Path, work: Path, minutes: float, eval_at: list[float],
             seed: int = 0) -> dict:
    """Train a nerfstudio method in its own environment and score its renders with our metrics."""
    import ns_env
    import numpy as np
    import torch

    from heritage_nerf.data import load_scene
    from heritage_nerf.eval.lpips import shared_lpips
    from heritage_nerf.eval.metrics import mean_metrics, psnr

    py, env = ns_env.python(), ns_env.env()
    shutil.rmtree(work, ignore_errors=True)
    cmd = [str(py), str(HERE / "peers" / "ns_driver.py"), "--method", method, "--data", str(ns_scene),
           "--out", str(work), "--seconds", str(60.0 * minutes), "--eval-at", ",".join(f"{t:g}" for t in eval_at),
           "--seed", str(seed)]
    work.mkdir(parents=True)
    with open(work / "log.txt", "w") as log:
        rc = subprocess.run(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=work).returncode
    if rc != 0:
        tail = [ln for ln in (work / "log.txt").read_text().splitlines() if ln.strip()][-2:]
        raise RuntimeError(f"{method} failed (exit {rc}): {' / '.join(tail)}")
    out = json.loads((work / "result.json").read_text())
    gt = load_scene(sensor, "test", DOWNSCALE)
    order = [gt.names.index(Path(f).stem) for f in out["test_files"]]
    gts = [gt.images[i] for i in order]
    lp = shared_lpips("cpu")

    def renders(ev_):
        return [torch.from_numpy(np.load(work / f)) for f in ev_["renders"]]

    final = out["evals"][-1]
    mets = mean_metrics(renders(final), gts, lp)
    curve = [(e["t"], sum(psnr(p, g) for p, g in zip(renders(e), gts)) / len(gts)) for e in out["evals"]]
    return {"psnr": mets["psnr"], "ssim": mets["ssim"], "lpips": mets["lpips"], "steps": out["steps"],
            "train_s": out["train_s"], "curve": curve, "views": len(gts), "peak_gb": out["peak_rss_gb"]}


# ---------------------------------------------------------------------------------------- cells
def cell(region: str, system: str, args) -> dict:
    """One (region, system) result, computed in this process."""
    root = Path(args.work)
    sensor = paper_data.build_sensor(region, root)
    work = root / region / system
    if system == TTQ:
        if args.target is None:
            raise RuntimeError(f"no NeRF baseline result for {region} yet: run vanilla-nerf first")
        row = run_ladder(sensor, work, args.target, preset=args.preset, steps=args.steps)
    elif system in OURS:
        folder, overrides = OURS[system]
        scene = sensor if folder == "sensor" else paper_data.build_sfm(region, root)
        snap = SNAPSHOT_S if (system == "ours-depth" and region == CURVE_REGION) else None
        row = run_ours(scene, work, args.minutes, dict(overrides), preset=args.preset, steps=args.steps,
                       snapshot_s=snap)
    else:
        ns_scene = paper_data.build_nerfstudio(sensor, DOWNSCALE)
        budget = 60.0 * args.minutes
        # extra renders for the plot: vanilla NeRF renders ~250 rays/s here (4 min for 3 views), so once
        fractions = (0.5,) if system == "vanilla-nerf" else (0.25, 0.5, 0.75)
        eval_at = [budget * f for f in fractions] if region == CURVE_REGION else []
        row = run_peer(system, ns_scene, sensor, work, args.minutes, eval_at, seed=args.seed)
    rss_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 ** 2
    row.update({"region": region, "system": system, "minutes": args.minutes, "downscale": DOWNSCALE,
                "peak_gb": max(row.get("peak_gb", 0.0), rss_gb)})
    return row


def machine() -> str:
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{os.cpu_count()} cores ({cpu}), no GPU used, torch {torch.__version__}, {time.strftime('%Y-%m-%d')}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=3.0, help="training budget of every system (default 3)")
    ap.add_argument("--regions", default=",".join(paper_data.REGIONS))
    ap.add_argument("--systems", default=",".join(SYSTEMS))
    ap.add_argument("--quick", action="store_true", help="one region, 1 minute per system")
    ap.add_argument("--preset", default="fast", help="our preset (default fast)")
    ap.add_argument("--steps", type=int, help="our step budget instead of minutes (tests)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--work", default=str(REPO / "runs" / "paper"), help="scratch folder (regions, runs)")
    ap.add_argument("--store", default=str(HERE / "paper_results.json"))
    ap.add_argument("--results", default=str(HERE / "results.md"), help="markdown file to write the section into")
    ap.add_argument("--figure", default=str(HERE / "figures" / "paper_psnr_time.png"))
    ap.add_argument("--target", type=float, help=argparse.SUPPRESS)  # a ladder cell's PSNR to reach
    ap.add_argument("--report-only", action="store_true", help="rebuild the tables from --store, run nothing")
    ap.add_argument("--cell", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.quick:
        args.minutes, args.regions = 1.0, CURVE_REGION
    if args.cell:
        region, system = args.cell.split("/")
        print(json.dumps(cell(region, system, args)))
        return 0
    if not paper_data.SOURCE.is_dir():
        print(f"skipped: {paper_data.SOURCE} is not there (../shared/datasets is needed)", file=sys.stderr)
        return 0
    store_path = Path(args.store)
    store = json.loads(store_path.read_text()) if store_path.exists() else {}
    cells = [] if args.report_only else [(g, s) for s in args.systems.split(",") for g in args.regions.split(",")]
    for region, system in cells:
        if system not in SYSTEMS or region not in paper_data.REGIONS:
            raise SystemExit(f"unknown cell {region}/{system}: regions {list(paper_data.REGIONS)}, "
                             f"systems {list(SYSTEMS)}")
        t0 = time.time()
        cmd = [sys.executable, __file__, "--cell", f"{region}/{system}", "--minutes", str(args.minutes),
               "--preset", args.preset, "--seed", str(args.seed), "--work", args.work]
        if args.steps:
            cmd += ["--steps", str(args.steps)]
        base = store.get(f"{region}/vanilla-nerf", {})
        if system == TTQ and "psnr" in base:
            cmd += ["--target", str(base["psnr"])]
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode != 0:
            lines = [ln for ln in out.stderr.strip().splitlines() if ln.strip()] or ["?"]
            print(out.stderr[-3000:], file=sys.stderr)
            row = {"region": region, "system": system, "minutes": args.minutes, "error": lines[-1][-300:]}
        else:
            row = json.loads(out.stdout.strip().splitlines()[-1])
        store[f"{region}/{system}"] = row
        store_path.write_text(json.dumps(store, indent=1) + "\n")  # after every cell: nothing is lost
        print(f"{region}/{system}: {row.get('psnr', row.get('error'))} ({time.time() - t0:.0f} s)", flush=True)
    rows = list(store.values())
    md = paper_report.markdown(rows, machine(), args.minutes, DOWNSCALE, Path(args.figure))
    paper_report.plot(rows, CURVE_REGION, Path(args.figure))
    from results import update_section

    update_section("paper", md, title="The method's own protocol: 10-view RGB-D regions (Tables 1-3)",
                   path=Path(args.results))
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
