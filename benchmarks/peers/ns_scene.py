"""A nerfstudio scene with exactly the pixels and split heritage-nerf sees, and a peer run on it.

``build(scene_dir, downscale, out)`` loads the scene's train and test splits with our loader
(any format it reads: transforms.json, LLFF, Blender) and writes ``out/transforms.json`` plus
``out/images/*.png``: the images as our loader gives them, each frame's camera-to-world (OpenGL
axes, nerfstudio's convention), per-frame intrinsics and distortion, and ``train_filenames`` /
``test_filenames`` so that nerfstudio trains and renders on the same views.

``run(method, ns_dir, scene_dir, downscale, work, minutes)`` trains the method for the budget in
the peers' own environment (peers/ns_driver.py) and scores its final renders with our metric
code against our test images (PSNR / SSIM / LPIPS-Alex).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def build(scene_dir: str | Path, downscale: int, out: Path) -> Path:
    """Write the nerfstudio copy of ``scene_dir`` at ``downscale`` into ``out`` (kept if there)."""
    import numpy as np
    from PIL import Image

    from heritage_nerf.data import load_scene

    if (out / "transforms.json").is_file():
        return out
    tmp = out.with_name(out.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "images").mkdir(parents=True)
    frames, split_files = [], {"train": [], "test": []}
    for split in ("train", "test"):
        sc = load_scene(scene_dir, split, downscale)
        h, w = sc.images.shape[1:3]
        for i, stem in enumerate(sc.names):
            name = f"images/{split}_{i:03d}_{stem}.png"
            img = (sc.images[i].clamp(0, 1).numpy() * 255.0 + 0.5).astype(np.uint8)
            Image.fromarray(img).save(tmp / name)
            fx, fy, cx, cy = (float(v) for v in sc.intrinsics[i])
            fr = {"file_path": name, "transform_matrix": sc.c2w[i].tolist(), "fl_x": fx, "fl_y": fy,
                  "cx": cx, "cy": cy, "w": w, "h": h}
            if sc.distortion is not None:
                fr.update(dict(zip(("k1", "k2", "p1", "p2"), (float(v) for v in sc.distortion[i]))))
            frames.append(fr)
            split_files[split].append(name)
    data = {"camera_model": "OPENCV", "frames": frames, "train_filenames": split_files["train"],
            "val_filenames": split_files["test"], "test_filenames": split_files["test"]}
    (tmp / "transforms.json").write_text(json.dumps(data, indent=1))
    shutil.rmtree(out, ignore_errors=True)
    tmp.rename(out)
    return out


def run(method: str, ns_dir: Path, scene_dir: str | Path, downscale: int, work: Path, minutes: float,
        seed: int = 0) -> dict:
    """Train ``method`` on ``ns_dir`` for ``minutes`` and score its test renders with our metrics."""
    sys.path.insert(0, str(HERE))
    import ns_env
    import numpy as np
    import torch

    from heritage_nerf.data import load_scene
    from heritage_nerf.eval.lpips import shared_lpips
    from heritage_nerf.eval.metrics import mean_metrics

    py, env = ns_env.python(), ns_env.env()
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    cmd = [str(py), str(HERE / "ns_driver.py"), "--method", method, "--data", str(ns_dir), "--out", str(work),
           "--seconds", str(60.0 * minutes), "--seed", str(seed)]
    with open(work / "log.txt", "w") as log:
        rc = subprocess.run(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=work).returncode
    if rc != 0:
        tail = [ln for ln in (work / "log.txt").read_text().splitlines() if ln.strip()][-2:]
        raise RuntimeError(f"{method} failed (exit {rc}): {' / '.join(tail)}")
    out = json.loads((work / "result.json").read_text())
    gt = load_scene(scene_dir, "test", downscale)
    # ns file names are images/test_{i:03d}_{stem}.png: the index is our test order
    order = [int(Path(f).name.split("_")[1]) for f in out["test_files"]]
    final = out["evals"][-1]
    renders = [torch.from_numpy(np.load(work / f)) for f in final["renders"]]
    mets = mean_metrics(renders, [gt.images[i] for i in order], shared_lpips("cpu"))
    return {"method": method, "psnr": mets["psnr"], "ssim": mets["ssim"], "lpips": mets["lpips"],
            "steps": out["steps"], "train_s": out["train_s"], "render_s": final.get("render_s"),
            "views": len(order), "peak_gb": out["peak_rss_gb"]}
