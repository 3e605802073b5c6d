"""The ``evaluate`` stage: how good is the result, on photos the model did not train on.

The capture held out 1 in 8 photos (``test_filenames``); this stage renders the baked asset --
what the viewer shows -- from each held-out camera at the training resolution with the reference
renderer, scores it against the photo (PSNR, SSIM, LPIPS-Alex), saves each pair side by side
(``evaluation/view_<i>.jpg``: the photo left, the render right) and gives a plain-language
verdict with advice drawn from the capture report (more photos, more overlap, less blur, a longer
budget). When the user asked to train on every photo, the views are not held out and the
verdict says the figures flatter the model.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

VERDICTS = (
    (25.0, 0.75, "good", "Good: the model reproduces photos it never saw closely."),
    (21.0, 0.55, "fair", "Fair: recognisable from new viewpoints, with soft detail and some haze."),
    (18.0, 0.0, "poor", "Poor: the shapes are there but blurred, with floaters between the cameras."),
    (-1e9, 0.0, "failed", "Failed: the model does not reproduce the views it did not train on."),
)
"""(least PSNR, least SSIM, label, sentence), best first."""
STRIP_HEIGHT = 240
"""Height of each saved photo / render pair (px)."""
OUTLIER_DB = 6.0
"""A held-out view this many dB below the mean of the others is named in the advice."""
MAX_VIEWS = 16
"""Most held-out views scored (evenly spread over them): a posed scene may hold out many."""


def verdict(metrics: dict | None, report: dict | None, train: dict | None, held_out: bool,
            previous: dict | None = None, per_view: list[dict] | None = None) -> dict:
    """``{"label", "text", "advice": [...]}`` for held-out ``metrics`` (None: none measured);
    ``previous``: photos were added, the previous asset scored on the same views
    (server/extend.compare_previous); ``per_view``: ``[{"name", "psnr"}]`` of the held-out views
    (one far below the others is named: it shows what the training photos do not)."""
    report, train = report or {}, train or {}
    advice = []
    n_in, n_reg = report.get("images_in") or 0, report.get("images_registered") or 0
    if metrics is None:
        label, text = "unknown", ("No photo was held out, so the model could not be checked on views it did not see "
                                  "(a capture of fewer than 5 photos keeps them all for training).")
    else:
        psnr, ssim = metrics.get("psnr") or 0.0, metrics.get("ssim") or 0.0
        label, text = next((lab, t) for p, s, lab, t in VERDICTS if psnr >= p and ssim >= s)
        if not held_out:
            text += (" These views were also trained on (you asked to train on every photo), so the figures "
                     "flatter the model.")
    if label in ("fair", "poor", "failed", "unknown"):
        if n_in and n_in < 20:
            advice.append(f"Take more photos: {n_in} is few; 30-60 from all around (or across a facade) "
                          "give the model far more to go on.")
        # a posed scene (or RGB-D frames) came with its cameras: nothing was left to place
        if n_in and report.get("images_registered") is not None and n_reg < n_in:
            advice.append(f"{n_in - n_reg} of {n_in} photos could not be placed: keep 60-80 % overlap between "
                          "neighbouring photos and move 10-20 degrees between them.")
        err = report.get("mean_reprojection_error")
        if err is not None and err > 1.0:
            advice.append(f"The photos line up poorly ({err:.2f} px mean reprojection error): avoid blur (hold "
                          "still, more light) and moving things in the frame.")
        if (report.get("points") or 0) and report["points"] < 2000:
            advice.append("Few matching features were found: plain or shiny surfaces need textured surroundings "
                          "in the frame.")
        seconds = train.get("elapsed") or 0
        if seconds and seconds < 8 * 60:
            took = f"{seconds / 60:.0f} minutes" if seconds >= 90 else f"{seconds:.0f} seconds"
            advice.append(f"Training had {took}: a larger budget gives it more steps.")
    if metrics is not None and per_view and len(per_view) >= 2:
        worst = min(per_view, key=lambda r: r["psnr"])
        rest = [r["psnr"] for r in per_view if r is not worst]
        others = float(np.mean(rest))
        if others - worst["psnr"] >= OUTLIER_DB:
            advice.append(f"{worst['name']} scored {worst['psnr']:.1f} dB against {others:.1f} dB for the other "
                          "held-out photos: it shows parts of the scene the training photos do not (something "
                          "near that camera, or a side nobody photographed). Take more photos around where it "
                          "was taken.")
    if previous is not None:
        new, old = previous["new_psnr"], previous["previous_psnr"]
        if previous["kept"] == "previous":
            text += (f" With the added photos the model scored {new:.2f} dB on these held-out photos, the previous "
                     f"one {old:.2f} dB: the previous model stays the project's (train longer, or add photos "
                     "that overlap the first ones more).")
        else:
            text += f" The added photos helped: {old:.2f} dB before, {new:.2f} dB now, on the same held-out photos."
    return {"label": label, "text": text, "advice": advice}


def _pair_jpeg(photo: np.ndarray, render: np.ndarray, path: Path) -> None:
    from PIL import Image

    h = STRIP_HEIGHT
    ims = [Image.fromarray(a).resize((max(1, round(a.shape[1] * h / a.shape[0])), h), Image.LANCZOS)
           for a in (photo, render)]
    out = Image.new("RGB", (ims[0].width + ims[1].width + 4, h), (255, 255, 255))
    out.paste(ims[0], (0, 0))
    out.paste(ims[1], (ims[0].width + 4, 0))
    tmp = path.with_suffix(".tmp.jpg")
    out.save(tmp, "JPEG", quality=88)
    tmp.replace(path)


def run_evaluate(ctx) -> dict:
    """Asset + the scene's held-out photos -> metrics, photo / render pairs and a verdict."""
    from heritage_nerf.data import SceneError, load_scene
    from heritage_nerf.eval.metrics import image_metrics
    from heritage_nerf.files import to_uint8
    from heritage_nerf.models.views import scene_camera
    from heritage_nerf.render.asset import load_asset
    from heritage_nerf.render.reference import render_asset
    from heritage_nerf.server.stage_base import SCENE_REPORT, scene_labels
    from heritage_nerf.server.stage_base import data_rel as _rel
    from heritage_nerf.server.stage_base import stage_input as _input

    asset_dir = _input(ctx, "bake", "asset")
    scene_dir = _input(ctx, "train", "scene")
    train = ctx.result["stages"].get("train", {})
    planned = ((ctx.result.get("plan") or {}).get("training") or {}).get("downscale", 1)
    downscale = int(train.get("downscale") or planned)
    out = ctx.dir / "evaluation"
    out.mkdir(parents=True, exist_ok=True)
    report = None
    if (scene_dir / SCENE_REPORT).is_file():
        report = json.loads((scene_dir / SCENE_REPORT).read_text())
    held = ((report or {}).get("extra") or {}).get("held_out") or {}
    held_out = not held.get("trained_on", False)
    try:
        test = load_scene(scene_dir, "test", downscale)
    except SceneError:
        test = None
    if test is None or test.num_images == 0:
        result = {"views": 0, "metrics": None, "held_out": held_out, "pairs": [],
                  "verdict": verdict(None, report, train, held_out)}
        (out / "evaluation.json").write_text(json.dumps(result, indent=2))
        ctx.artifact("evaluation", out / "evaluation.json")
        return result
    asset = load_asset(asset_dir, ctx.torch_device())
    labels = scene_labels(ctx.store, ctx.job["project_id"])
    rows, pairs = [], []
    picks = sorted(set(np.linspace(0, test.num_images - 1, min(MAX_VIEWS, test.num_images)).round().astype(int)))
    n = len(picks)
    ctx.phase("views", 0, n)
    render_s = 0.0
    for k, i in enumerate(picks):
        t0 = time.monotonic()
        rgb = render_asset(asset, scene_camera(test, i))["rgb"].clamp(0, 1)
        render_s += time.monotonic() - t0
        gt = test.images[i]
        m = image_metrics(rgb, gt)
        rows.append({"name": labels.get(test.names[i], test.names[i]),
                     **{key: round(float(v), 4) for key, v in m.items()}})
        path = out / f"view_{k}.jpg"
        _pair_jpeg(to_uint8(gt), to_uint8(rgb), path)
        pairs.append({**rows[-1], "file": path.name})
        ctx.phase("views", k + 1, n)
    mean = {k: round(float(np.mean([r[k] for r in rows])), 4) for k in ("psnr", "ssim", "lpips")}
    from heritage_nerf.server.extend import compare_previous

    # photos added to an earlier capture: the previous asset ships until the new one beats it
    previous = compare_previous(ctx, mean, test, picks,
                                lambda a, i: render_asset(a, scene_camera(test, i))["rgb"].clamp(0, 1))
    result = {"views": n, "metrics": mean, "per_view": rows, "held_out": held_out, "pairs": pairs,
              "width": int(test.width), "height": int(test.height), "downscale": downscale,
              # the reference renderer on this asset, for the video's ETA (server/jobs._video_job)
              "render_s_per_mpix": round(render_s / (n * test.width * test.height / 1e6), 3),
              "verdict": verdict(mean, report, train, held_out, previous, rows), "previous": previous}
    (out / "evaluation.json").write_text(json.dumps(result, indent=2))
    ctx.artifact("evaluation", out / "evaluation.json")
    return {**result, "dir": _rel(ctx, out)}
