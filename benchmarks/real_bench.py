"""Real captures benchmark: an object in its room, a forward-facing scene, an RGB-D room, a few
photos of a façade, and lego (must not regress) -- held-out views only.

For each scene a fresh process trains the ``fast`` preset for a wall-clock budget (the scene's
kind picks its scene space: models/space), evaluates the binary (shipped) model on the held-out
views, bakes the asset and scores it with the reference renderer (the viewer's maths), and saves
``benchmarks/figures/real_<scene>.png``: held-out photos above our baked renders. Results go to
``benchmarks/results.md`` (section ``real``).

Scenes (``../shared/datasets``; skipped with a note when absent):

- ``fox``: instant-ngp fox, 50 photos, sorted index % 8 == 0 held out (7 views), downscale 4;
- ``fern``: LLFF fern, images_8 (504x378), llffhold 8;
- ``kitchen`` / ``kitchen-nodepth``: 7-Scenes redkitchen RGB-D, frames 0, 10, ..., 990, every 8th
  held out, downscale 4, with and without the sensor-depth loss (depth RMSE reported);
- ``sceaux``: 11 photos of a castle through ``hnerf process`` first (SfM, sparse depth), every
  8th held out, downscale 4;
- ``lego``: the bundled lego 100x100, 25 test views; ``lego200`` / ``lego400``: the shared
  800x800 lego at 200 / 400 px (downscale 4 / 2), the same 25 test views.

Each row also reports the held-out PSNR of both models at the end of every stage (the run's
``HeldOut`` events, ``TrainConfig.holdout_views`` of the test views), hits per ray over the
schedule, and the seconds spent evaluating and baking.

Usage::

    .venv/bin/python benchmarks/real_bench.py [--minutes 10 | --minutes fox=10,kitchen=3] [--scenes fox,fern,...]
                                              [--quick] [--peers fox,fern] [--keep DIR]

``--peers``: nerfstudio's nerfacto on the same scenes, pixels and held-out views, for the same
budget, in its own environment (benchmarks/peers/ns_env.py builds it: ~8 GB, a few minutes),
scored with our metric code; rows ``nerfacto`` beside ours.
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

SHARED = Path(os.environ.get("HNERF_SHARED", REPO.parent / "shared")) / "datasets"
SCENES_DIR = REPO / "runs" / "bench-scenes"
STORE = REPO / "benchmarks" / "real_results.json"  # the latest row of each scene: the table is built from all
FIGURES = REPO / "benchmarks" / "figures"
ALL = ["fox", "fern", "kitchen", "kitchen-nodepth", "sceaux", "lego", "lego200", "lego400"]


def scene_source(name: str) -> tuple[str, int, dict]:
    """``(scene dir, downscale, train overrides)``; processes captures on first use."""
    if name == "lego":
        return str(REPO / "samples" / "lego_100"), 1, {}
    if name in ("lego200", "lego400"):
        return _need(SHARED / "nerf_synthetic" / "lego"), 4 if name == "lego200" else 2, {}
    if name == "fox":
        return _need(SHARED / "instant_ngp_fox" / "fox"), 4, {}
    if name == "fern":
        return _need(SHARED / "nerf_llff_data" / "fern"), 8, {}
    if name.startswith("kitchen"):
        out = _processed("kitchen", ["--rgbd", _need(SHARED / "7scenes_redkitchen_tsdf_fusion" / "data")])
        return out, 4, ({"depth_weight": 0.0} if name == "kitchen-nodepth" else {})
    if name == "sceaux":
        return _processed("sceaux", ["--images", _need(SHARED / "sceaux_castle" / "images"),
                                     "--max-size", "1200"]), 4, {}
    raise SystemExit(f"unknown scene {name!r}; choose from {', '.join(ALL)}")


def _need(path: Path) -> str:
    if not path.exists():
        raise FileNotFoundError(f"{path} is not there (../shared/datasets is needed for this scene)")
    return str(path)


def _processed(name: str, args: list[str]) -> str:
    out = SCENES_DIR / name
    if not (out / "transforms.json").is_file():
        cmd = [str(REPO / ".venv" / "bin" / "hnerf"), "process", *args, "--out", str(out)]
        print("+", " ".join(cmd), flush=True)
        subprocess.run(cmd, check=True)
    return str(out)


def one(name: str, minutes: float | None, device: str, overrides: dict | None = None, steps: int | None = None,
        tag: str = "", kind: str | None = None, data_dir: str | None = None) -> dict:
    """Train, evaluate, bake, evaluate the asset and draw the figure, in this process.

    ``overrides``: extra TrainConfig fields (screening runs, ``--set``); ``steps``: a step budget
    instead of minutes (screening side by side: the result does not depend on the machine's load);
    ``tag``: a screening run's name; its figure goes to ``runs/screen/<scene>-<tag>.png`` (the
    table's figures stay); ``data_dir``: train on this copy of the scene instead (a screen of an
    edited ``transforms.json``: the same photos with another ``aabb``, say)."""
    import torch

    from heritage_nerf.bake import bake_run
    from heritage_nerf.data import load_scene
    from heritage_nerf.eval.run_eval import evaluate_run
    from heritage_nerf.files import png_bytes, to_uint8, write_atomic
    from heritage_nerf.models.views import scene_camera
    from heritage_nerf.render import evaluate_asset, load_asset, render_asset
    from heritage_nerf.training import train

    data, ds, scene_over = scene_source(name)
    data = data_dir or data
    asked = dict(overrides or {})
    figure = REPO / "runs" / "screen" / f"{name}-{tag}.png" if tag else FIGURES / f"real_{name}.png"
    keep = os.environ.get("HNERF_BENCH_KEEP")  # a folder to keep each scene's run and asset in
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(keep) / name if keep else Path(tmp)
        if keep:
            import shutil

            shutil.rmtree(base, ignore_errors=True)
        run, asset_dir = base / "run", base / "asset"
        merged = {**scene_over, **asked}
        if "model" in scene_over and "model" in asked:
            merged["model"] = {**scene_over["model"], **asked["model"]}
        res = train(data, run, preset="fast", minutes=minutes, steps=steps, downscale=ds, device=device,
                    overrides=merged, kind=kind)
        log = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if line.strip()]
        t0 = time.monotonic()
        ev = evaluate_run(run, device=device)
        t1 = time.monotonic()
        bake_run(run, asset_dir)
        t2 = time.monotonic()
        ea = evaluate_asset(asset_dir, device=device)
        # the figure: up to 4 held-out photos above the baked asset's renders
        scene = load_scene(data, "test", ds)
        asset = load_asset(asset_dir, torch.device(device))
        pick = list(range(min(4, scene.num_images)))
        top = torch.cat([scene.images[i] for i in pick], 1)
        bottom = torch.cat([render_asset(asset, scene_camera(scene, i))["rgb"].clamp(0, 1) for i in pick], 1)
        write_atomic(figure, png_bytes(to_uint8(torch.cat([top, bottom], 0))))
        viewer = _viewer_shots(asset_dir, figure.with_name(figure.stem + "_viewer.png"))
    rss_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 ** 2
    progress = [e for e in log if e["event"] == "progress"]
    held = [{k: e[k] for k in ("stage", "step", "continuous", "binary", "seconds")} for e in log
            if e["event"] == "heldout"]
    hpr = [e["hits_per_ray"] for e in progress]
    last = [e["psnr"] for e in progress[-8:]]  # training PSNR of the last logged batches
    return {"scene": name, "minutes": minutes, "tag": tag, "overrides": asked, "steps": res["step"],
            "train_s": res["elapsed"],
            "hits_per_ray": sum(hpr) / len(hpr) if hpr else None,
            "hits_per_ray_stage1": _mean([e["hits_per_ray"] for e in progress if e["stage"] == 1]),
            "train_psnr": _mean(last), "quads": ea.get("counts", {}).get("kept"), "viewer": viewer,
            "eval_s": t1 - t0, "bake_s": t2 - t1, "held_out": held,
            "kind": res.get("kind"), "space": res.get("space", {}).get("kind"), "grid": res.get("space", {}).get("res"),
            "views": ev.get("views"), "binary": ev["binary"], "continuous": ev["continuous"],
            "baked": ea["baked"], "asset_mb": ea["asset_mb"], "peak_gb": rss_gb}


def _viewer_shots(asset_dir: Path, out: Path) -> str | None:
    """Chromium screenshots of the asset in the web viewer from a held-out camera and from a view
    halfway between two training photos (benchmarks/real_viewer_shots.py); the reason when no
    browser can run here."""
    from heritage_nerf.files import png_bytes, write_atomic
    from heritage_nerf.viewer.browser import unavailable

    why = unavailable()
    if why:
        return f"no viewer screenshots: {why}"
    import real_viewer_shots

    res = real_viewer_shots.shots(asset_dir)
    write_atomic(out, png_bytes(res["image"]))
    return f"{out.name}: held-out view {res['view']}, halfway between training photos {res['pair']}"


PROTOCOL = {
    "fox": "instant-ngp fox, 1 in 8 of the 50 photos held out, 270×480",
    "fern": "LLFF fern, llffhold 8, 504×378",
    "kitchen": "7-Scenes redkitchen RGB-D, frames 0, 10, …; every 8th held out, 160×120, sensor depth",
    "kitchen-nodepth": "the same without the depth loss",
    "sceaux": "sceaux castle, 11 photos through `hnerf process`, every 8th held out, 300×225",
    "lego": "lego 100×100, 25 test views",
    "lego200": "lego 200×200, 25 test views",
    "lego400": "lego 400×400, 25 test views",
}


def _mean(v: list[float]) -> float | None:
    return sum(v) / len(v) if v else None


def _held_cell(r: dict) -> str:
    """Held-out PSNR at the stage ends: continuous / binary per stage, then the gap from the
    continuous model's best to the shipped binary model."""
    held = r.get("held_out") or []
    if not held:
        return "–"
    parts = []
    for h in held:
        c = "–" if h["continuous"] is None else f"{h['continuous']:.2f}"
        parts.append(f"{h['stage']}: {c} / {h['binary']:.2f}")
    best = max((h["continuous"] for h in held if h["continuous"] is not None), default=None)
    gap = "" if best is None else f"; best cont. − final bin. {best - held[-1]['binary']:+.2f}"
    return ", ".join(parts) + gap


def peer(name: str, minutes: float, method: str = "nerfacto") -> dict:
    """A nerfstudio peer on scene ``name`` (benchmarks/peers/ns_scene.py), in this process."""
    sys.path.insert(0, str(REPO / "benchmarks" / "peers"))
    import ns_scene

    data, ds, _ = scene_source(name)
    ns_dir = ns_scene.build(data, ds, SCENES_DIR / f"ns-{name}-{ds}")
    row = ns_scene.run(method, ns_dir, data, ds, REPO / "runs" / "peers" / "work" / f"{method}-{name}", minutes)
    return {"scene": name, "system": method, "minutes": minutes, **row}


def peer_table(rows: list[dict]) -> str:
    if not rows:
        return ""
    lines = ["", "Peers on the same pixels and held-out views (nerfstudio 1.1.5 in its own venv, 1024 rays per "
             "step, training iterations timed alone; scored with our metric code):", "",
             "| scene | system | budget | steps | PSNR / SSIM / LPIPS | render s | peak mem |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        rs = "–" if r.get("render_s") is None else f"{r['render_s']:.0f}"
        lines.append(f"| {r['scene']} | {r['system']} | {r['minutes']:g} min | {r['steps']} | "
                     f"{r['psnr']:.2f} / {r['ssim']:.3f} / {r['lpips']:.3f} | {rs} | {r['peak_gb']:.2f} GB |")
    return "\n".join(lines)


def table(rows: list[dict], device: str, skipped: list[str]) -> str:
    cpu = platform.processor() or platform.machine()
    lines = [f"`fast` preset, {device} ({os.cpu_count()} cores, {cpu}), held-out views only. "
             "Command: `.venv/bin/python benchmarks/real_bench.py`. Pictures: `benchmarks/figures/real_*.png` "
             "(held-out photos above the baked asset rendered with the viewer's maths) and "
             "`real_*_viewer.png` (Chromium: a held-out photo, the web viewer from its camera, the viewer "
             "halfway between the two nearest training photos).", "",
             "| scene | protocol | kind → space (grid) | budget | steps | hits/ray (stage 1) | "
             "binary PSNR / SSIM / LPIPS | baked PSNR | continuous PSNR | held-out at stage ends (cont. / bin.) | "
             "depth RMSE | eval / bake | asset | quads | peak mem |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        b, c, k = r["binary"], r["continuous"], r["baked"]
        depth = f"{b['depth_rmse']:.3f}" if "depth_rmse" in b else "–"
        hpr = "–" if r.get("hits_per_ray") is None else f"{r['hits_per_ray']:.1f}"
        if r.get("hits_per_ray_stage1") is not None:
            hpr += f" ({r['hits_per_ray_stage1']:.1f})"
        times = "–" if "eval_s" not in r else f"{r['eval_s']:.0f} / {r['bake_s']:.0f} s"
        lines.append(f"| {r['scene']} | {PROTOCOL[r['scene']]} | {r['kind']} → {r['space']} ({r['grid']}³) | "
                     f"{r['minutes']:g} min | {r['steps']} | {hpr} | "
                     f"{b['psnr']:.2f} / {b['ssim']:.3f} / {b['lpips']:.3f} | {k['psnr']:.2f} | {c['psnr']:.2f} | "
                     f"{_held_cell(r)} | {depth} | {times} | {r['asset_mb']:.1f} MB | "
                     f"{'–' if r.get('quads') is None else format(r['quads'], ',')} | {r['peak_gb']:.2f} GB |")
    for s in skipped:
        lines.append(f"\nSkipped: {s}")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", default="10",
                    help="budget per scene: one number, or scene=minutes pairs (fox=10,kitchen=3); default 10")
    ap.add_argument("--scenes", default=",".join(ALL))
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--quick", action="store_true", help="1 minute per scene (a smoke run)")
    ap.add_argument("--peers", default="", help="scenes to run nerfacto on too (e.g. fox,fern)")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--one-peer", help=argparse.SUPPRESS)
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument("--keep", help="keep each scene's run and asset in KEEP/<scene> (default: a temporary folder)")
    args = ap.parse_args()
    if args.keep:
        os.environ["HNERF_BENCH_KEEP"] = str(Path(args.keep).resolve())  # read by the --one children
    budgets = dict(kv.split("=") for kv in args.minutes.split(",") if "=" in kv)
    default = 10.0 if budgets else float(args.minutes)
    if args.one:
        print(json.dumps(one(args.one, 1.0 if args.quick else float(args.minutes), args.device)))
        return 0
    if args.one_peer:
        print(json.dumps(peer(args.one_peer, 1.0 if args.quick else float(args.minutes))))
        return 0
    rows, skipped = [], []
    for name in args.scenes.split(","):
        t0 = time.time()
        minutes = 1.0 if args.quick else float(budgets.get(name, default))
        out = subprocess.run([sys.executable, __file__, "--one", name, "--minutes", str(minutes),
                              "--device", args.device], capture_output=True, text=True)
        if out.returncode != 0:
            tail = out.stderr.strip().splitlines()[-1:] or ["?"]
            print(out.stderr[-3000:], file=sys.stderr)
            skipped.append(f"{name}: {tail[0]}")
            continue
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        print(json.dumps(rows[-1]), f"({time.time() - t0:.0f} s)", flush=True)
    peers = []
    for name in [n for n in args.peers.split(",") if n]:
        minutes = 1.0 if args.quick else float(budgets.get(name, default))
        out = subprocess.run([sys.executable, __file__, "--one-peer", name, "--minutes", str(minutes)],
                             capture_output=True, text=True)
        if out.returncode != 0:
            tail = out.stderr.strip().splitlines()[-1:] or ["?"]
            print(out.stderr[-3000:], file=sys.stderr)
            skipped.append(f"nerfacto on {name}: {tail[0]}")
            continue
        peers.append(json.loads(out.stdout.strip().splitlines()[-1]))
        print(json.dumps(peers[-1]), flush=True)
    if args.no_write:
        print(table(rows, args.device, skipped) + peer_table(peers))
        return 0
    store = json.loads(STORE.read_text()) if STORE.exists() else {}
    store.update({r["scene"]: r for r in rows})
    store.update({f"{r['system']}:{r['scene']}": r for r in peers})
    STORE.write_text(json.dumps(store, indent=1) + "\n")
    ordered = [store[k] for k in ALL if k in store]
    peer_rows = [v for k, v in store.items() if ":" in k]
    md = table(ordered, args.device, skipped) + peer_table(peer_rows)
    print(md)
    update_section("real", md, title="Real captures (held-out views)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
