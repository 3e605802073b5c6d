"""Where does a training run gain and lose quality? Binary-model PSNR over the schedule.

Trains lego 100x100 with a preset for ``--minutes``, copying the run at every checkpoint (one a
minute), then renders each copy's binary model (2x2 supersampled; quantised once the last stage
has started, as shipped) on test and train views and splits the squared error of the train views
into object-interior, object-edge (partially covered in the model or the ground truth) and
background pixels. Prints one row per copy; writes nothing.

Usage::

    .venv/bin/python benchmarks/train_curve.py [--minutes 10] [--preset fast] [--keep DIR]
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from heritage_nerf.data import load_scene  # noqa: E402
from heritage_nerf.eval.metrics import psnr  # noqa: E402
from heritage_nerf.models.views import render_view, scene_camera  # noqa: E402
from heritage_nerf.training import events as ev  # noqa: E402
from heritage_nerf.training import load_model, train  # noqa: E402

DATA = REPO / "samples" / "lego_100"


def snapshot_row(run: Path, test, train_scene) -> dict:
    model, info, meta, _ = load_model(run, "cpu")
    quantize = meta.get("stage", 0) >= 3 and info.config.quantize_final
    row = {"step": meta.get("step"), "stage": meta.get("stage"), "elapsed": meta.get("elapsed", 0.0)}
    for name, scene, views in (("test", test, range(0, 25, 2)), ("train", train_scene, range(0, 100, 8))):
        scores, parts, counts = [], {"interior": 0.0, "edge": 0.0, "bg": 0.0}, {"interior": 0, "edge": 0, "bg": 0}
        for i in views:
            r = render_view(model, scene_camera(scene, i), scene.background, binary=True,
                            supersample=info.config.supersample, quantize=quantize)
            img, gt = r["rgb_binary"].clamp(0, 1), scene.images[i]
            scores.append(psnr(img, gt))
            if scene.masks is not None:
                err, cov, a = ((img - gt) ** 2).mean(-1), r["acc_binary"], scene.masks[i]
                inner, empty = (a > 0.99) & (cov > 0.99), (a < 0.01) & (cov < 0.01)
                for k, m in (("interior", inner), ("edge", ~inner & ~empty), ("bg", empty)):
                    parts[k] += float(err[m].sum())
                    counts[k] += int(m.sum())
        row[name] = sum(scores) / len(scores)
        if name == "train" and sum(counts.values()):
            row["mse"] = {k: parts[k] / max(1, counts[k]) for k in parts}
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--preset", default="fast")
    ap.add_argument("--keep", help="keep the run and its copies in this directory")
    args = ap.parse_args()
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="hnerf-curve-"))
    run, snaps = root / "run", root / "snapshots"
    snaps.mkdir(parents=True, exist_ok=True)

    def sink(e) -> None:
        if isinstance(e, ev.CheckpointSaved):
            shutil.copytree(run, snaps / f"step{e.step:06d}", dirs_exist_ok=True)

    train(DATA, run, preset=args.preset, minutes=args.minutes, sink=sink, overrides={"checkpoint_minutes": 1.0})
    test, train_scene = load_scene(DATA, "test"), load_scene(DATA, "train")
    print("| step | stage | s | test PSNR | train PSNR | train MSE interior / edge / bg |")
    print("|---|---|---|---|---|---|")
    seen = set()
    for snap in sorted(snaps.iterdir()) + [run]:
        r = snapshot_row(snap, test, train_scene)
        if r["step"] in seen:  # the final checkpoint was copied too
            continue
        seen.add(r["step"])
        mse = r.get("mse", {})
        split = " / ".join(f"{mse[k]:.4f}" for k in ("interior", "edge", "bg")) if mse else "n/a"
        print(f"| {r['step']} | {r['stage']} | {r['elapsed']:.0f} | {r['test']:.2f} | {r['train']:.2f} | {split} |",
              flush=True)
    if not args.keep:
        shutil.rmtree(root, ignore_errors=True)
    return 0 if math.isfinite(r["test"]) else 1


if __name__ == "__main__":
    sys.exit(main())
