"""More photos for a project: a pipeline job with ``add_photos`` continues the last capture.

The verdict of a first job often says "take more photos from there". The user uploads them to
the same project and starts a pipeline with ``add_photos``; then

- **process** registers the photos uploaded since the last scene into it (capture/extend: the
  previous COLMAP reconstruction continued, the result mapped onto the previous frame), so the
  project's annotations, measurements and tours stay where they were;
- **train** starts from the last run's model (training/warm) instead of from scratch;
- **evaluate** scores the new asset *and the previous one* on the new scene's held-out photos
  (the previous held-out photos and 1 in 8 of the new); when the previous one scores higher it
  stays the project's asset (registered again as the latest ``asset`` artifact) and the job's
  result and verdict say so.
"""

from __future__ import annotations

import json
from pathlib import Path

from fastapi import HTTPException


def _used_uploads(store, scene: dict) -> tuple[dict, set[str]]:
    """The job that made ``scene`` (an artifact row) and every upload it and its predecessors used."""
    job = store.job(scene["job_id"]) or {}
    inputs = (job.get("params") or {}).get("inputs") or {}
    used = set(inputs.get("uploads") or [])
    used |= set((inputs.get("previous") or {}).get("used") or [])  # that job added photos itself
    return job, used


def new_photos(store, pid: str) -> int | None:
    """Photos uploaded since the project's last scene (None: no scene yet) -- what the app offers
    to add."""
    scene = store.latest_artifact(pid, "scene")
    if scene is None:
        return None
    _, used = _used_uploads(store, scene)
    return sum(1 for u in store.uploads(pid) if u["id"] not in used and u["kind"] == "image")


def previous_inputs(store, pid: str, data_dir: Path) -> dict:
    """What an ``add_photos`` pipeline continues: ``{"uploads": new photo ids, "previous": {scene,
    run, asset, labels}}`` (data-dir paths). 422 with a sentence when there is nothing to add to
    or nothing new to add."""
    scene = store.latest_artifact(pid, "scene")
    if scene is None:
        raise HTTPException(422, "this project has no scene to add photos to yet: run a pipeline job on the first "
                                 "photos, then add more")
    job, used = _used_uploads(store, scene)
    stages = (job.get("result") or {}).get("stages") or {}
    new = [u for u in store.uploads(pid) if u["id"] not in used]
    if any(u["kind"] != "image" for u in new):
        raise HTTPException(422, "only photos can be added to a capture; the new uploads include a "
                                 f"{next(u['kind'] for u in new if u['kind'] != 'image')}: delete it, or start a "
                                 "new project for it")
    if not new:
        raise HTTPException(422, "no new photos since the last capture: upload the photos to add first")
    report = Path(data_dir) / scene["path"] / "capture_report.json"
    source = json.loads(report.read_text()).get("source") if report.is_file() else None
    if source not in ("images", "video"):
        raise HTTPException(422, "the project's scene was not made from photos (a posed scene or RGB-D frames): "
                                 "photos cannot be registered into it")
    run, asset = store.latest_artifact(pid, "run"), store.latest_artifact(pid, "asset")
    labels = (stages.get("process") or {}).get("labels") or {}
    return {"uploads": [u["id"] for u in new],
            "previous": {"scene": scene["path"], "run": run["path"] if run else None,
                         "asset": asset["path"] if asset else None, "labels": labels,
                         "used": sorted(used)}}


def process_more(ctx, uploads: list[dict], out: Path, opts, progress) -> dict:
    """The new photos ``uploads`` registered into the previous scene -> ``out``; returns the labels
    (scene image name -> the photo's name as uploaded) of the old and new photos."""
    from heritage_nerf.capture.extend import add_images

    prev = ctx.params["inputs"]["previous"]
    work = ctx.dir / "work" / "new-photos"
    work.mkdir(parents=True)
    from heritage_nerf.server.stage_base import link_photos

    labels = dict(prev.get("labels") or {})
    first = len(labels) or len(list((ctx.path(prev["scene"]) / "images").glob("*.png")))
    labels.update(link_photos(ctx, uploads, work, first))  # numbered after the previous photos
    add_images(ctx.path(prev["scene"]), work, out, opts, progress)
    return labels


def compare_previous(ctx, new_mean: dict | None, test, picks, render) -> dict | None:
    """Score the previous asset on the same held-out views (``render(asset, i) -> [H, W, 3]``);
    when it beats the new one, register it and its run again as the project's latest. Returns
    ``{"previous_psnr", "new_psnr", "kept": "previous" | "new"}`` (None: no previous asset)."""
    prev = ((ctx.params.get("inputs") or {}).get("previous") or {}).get("asset")
    if not prev or new_mean is None or not (ctx.path(prev) / "manifest.json").is_file():
        return None
    from heritage_nerf.eval.metrics import psnr
    from heritage_nerf.render.asset import load_asset

    asset = load_asset(ctx.path(prev), ctx.torch_device())
    vals = [psnr(render(asset, i), test.images[i]) for i in picks]
    prev_psnr = round(float(sum(vals) / len(vals)), 4)
    kept = "previous" if prev_psnr > new_mean["psnr"] else "new"
    if kept == "previous":  # what ships stays what shipped: its asset, and the run it was baked from
        ctx.artifact("asset", ctx.path(prev))
        run = ctx.params["inputs"]["previous"].get("run")
        if run and ctx.path(run).is_dir():
            ctx.artifact("run", ctx.path(run))
    return {"previous_psnr": prev_psnr, "new_psnr": new_mean["psnr"], "kept": kept}
