"""Train a nerfstudio method for a wall-clock budget and save its renders of the held-out views.

Runs inside the peers' own virtual environment (benchmarks/peers/venv.py), never in the
package's: it imports nerfstudio only. The clock times training iterations alone (nerfstudio's
own setup, data loading before step 1 and the renders below are excluded), as
``../shared/docs/peers.md`` says a fair budget must. At each ``--eval-at`` second (and at the
end) the model renders every held-out camera in eval mode; the renders are written as float32
``.npy`` ``[H, W, 3]`` in [0, 1], scored later with heritage-nerf's own metric code.

Usage (by benchmarks/paper_tables.py)::

    ns-venv/bin/python ns_driver.py --method nerfacto --data NS_SCENE --out DIR --seconds 180
                                    [--eval-at 60,120] [--rays 1024] [--seed 0]

Writes ``DIR/result.json``: ``{"method", "steps", "train_s", "evals": [{"t", "step", "renders":
[file, ...]}], "test_files": [...], "peak_rss_gb"}``.
"""

from __future__ import annotations

import argparse
import json
import random
import resource
import sys
import time
from pathlib import Path


def method_args(method: str, data: Path, out: Path, rays: int, seed: int) -> list[str]:
    """ns-train arguments: CPU, torch backend, no periodic eval / save / viewer (peers.md)."""
    common = ["--machine.device-type", "cpu", "--machine.seed", str(seed), "--mixed-precision", "False",
              "--vis", "tensorboard", "--output-dir", str(out), "--max-num-iterations", "10000000",
              "--steps-per-save", "10000000", "--steps-per-eval-batch", "10000000",
              "--steps-per-eval-image", "10000000", "--steps-per-eval-all-images", "10000000",
              "--pipeline.datamanager.train-num-rays-per-batch", str(rays),
              # renders in chunks of 4096 rays: the default 32768 is several times slower on a CPU
              "--pipeline.model.eval-num-rays-per-chunk", "4096"]
    if method == "nerfacto":
        extra = ["--pipeline.model.implementation", "torch"]
    elif method == "vanilla-nerf":
        # nerfstudio's default near/far (2, 6) are for the blender scenes; the nerfstudio-data parser
        # scales the cameras into [-1, 1]^3, so a room seen from inside needs planes that fit that.
        extra = ["--pipeline.model.collider-params", "near_plane", "0.05", "far_plane", "3.5"]
    else:
        raise SystemExit(f"unsupported method {method!r}")
    parser = ["nerfstudio-data", "--data", str(data), "--downscale-factor", "1"]
    return [method, *common, *extra, *parser]


def render_views(pipeline, out: Path, tag: str) -> list[str]:
    import numpy as np
    import torch

    dataset = pipeline.datamanager.eval_dataset
    pipeline.eval()
    files = []
    with torch.no_grad():
        for i in range(len(dataset)):
            cam = dataset.cameras[i : i + 1]
            outs = pipeline.model.get_outputs_for_camera(cam)
            rgb = outs["rgb"] if "rgb" in outs else outs["rgb_fine"]  # vanilla NeRF: the fine network's
            rgb = rgb.clamp(0, 1).float().cpu().numpy()
            name = f"{tag}_view{i:02d}.npy"
            np.save(out / name, rgb)
            files.append(name)
    pipeline.train()
    return files


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--method", required=True)
    ap.add_argument("--data", required=True, type=Path)
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--seconds", required=True, type=float)
    ap.add_argument("--eval-at", default="", help="comma-separated training seconds for extra renders")
    ap.add_argument("--rays", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    import numpy as np
    import torch
    import tyro
    from nerfstudio.configs.method_configs import AnnotatedBaseConfigUnion
    from nerfstudio.engine.callbacks import TrainingCallbackLocation

    args.out.mkdir(parents=True, exist_ok=True)
    config = tyro.cli(AnnotatedBaseConfigUnion, args=method_args(args.method, args.data, args.out / "ns",
                                                                  args.rays, args.seed))
    config.set_timestamp()
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    trainer = config.setup(local_rank=0, world_size=1)
    trainer.setup()
    pipeline = trainer.pipeline
    test_files = [str(Path(p).name) for p in pipeline.datamanager.eval_dataset._dataparser_outputs.image_filenames]

    marks = sorted(float(t) for t in args.eval_at.split(",") if t.strip() and float(t) < args.seconds)
    evals, elapsed, step = [], 0.0, 0
    while elapsed < args.seconds:
        t0 = time.monotonic()
        pipeline.train()
        for cb in trainer.callbacks:
            cb.run_callback_at_location(step, location=TrainingCallbackLocation.BEFORE_TRAIN_ITERATION)
        loss, _, _ = trainer.train_iteration(step)
        for cb in trainer.callbacks:
            cb.run_callback_at_location(step, location=TrainingCallbackLocation.AFTER_TRAIN_ITERATION)
        elapsed += time.monotonic() - t0
        step += 1
        if not torch.isfinite(loss):
            print(f"non-finite loss at step {step}", file=sys.stderr)
        while marks and elapsed >= marks[0]:
            marks.pop(0)
            r0 = time.monotonic()
            evals.append({"t": elapsed, "step": step, "renders": render_views(pipeline, args.out, f"t{len(evals)}")})
            evals[-1]["render_s"] = time.monotonic() - r0
            print(json.dumps(evals[-1]), flush=True)
    r0 = time.monotonic()
    evals.append({"t": elapsed, "step": step, "renders": render_views(pipeline, args.out, "final")})
    evals[-1]["render_s"] = time.monotonic() - r0
    result = {"method": args.method, "steps": step, "train_s": elapsed, "evals": evals, "test_files": test_files,
              "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 ** 2}
    (args.out / "result.json").write_text(json.dumps(result, indent=1))
    print(json.dumps({"steps": step, "train_s": elapsed}))
    return 0


if __name__ == "__main__":  # nerfstudio's parallel data manager spawns workers: keep the guard
    sys.exit(main())
