"""The four job stages, each a call into the library's public API with the job's folders.

Each ``run_<stage>(ctx)`` reads its input from the stage before it in the same job (a pipeline) or
from the job's parameters (a lone job: paths the server resolved from the project's artifacts when
the job was created, relative to the data dir), writes under ``ctx.dir``, registers its artifacts
and returns what the job's ``result`` records for it.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from pathlib import Path

import numpy as np

SCENE_REPORT = "capture_report.json"


def user_message(e: Exception) -> str:
    """A library error as the one line (plus advice) a user reads."""
    text = str(e).strip() or type(e).__name__
    known = ("CaptureError", "SceneError", "RunError", "BakeError", "AssetError", "VideoError", "CameraPathError")
    return text if type(e).__name__ in known else f"{type(e).__name__}: {text}"


def _input(ctx, stage: str, key: str) -> Path:
    done = ctx.result["stages"].get(stage)
    rel = done[key] if done else ctx.params.get("inputs", {}).get(key)
    if not rel:
        from heritage_nerf.server.jobs import JobFailed

        raise JobFailed(f"this job has no {key} to work on: run a {stage} job first")
    return ctx.path(rel)


def _rel(ctx, p: Path) -> str:
    return str(p.relative_to(ctx.data_dir))


# ---------------------------------------------------------------------------------- process
def run_process(ctx) -> dict:
    """Uploads -> posed scene (``scene/``): a posed scene zip is taken as it is, an RGB-D zip goes
    to :func:`process_rgbd`, one video to :func:`process_video`, photos to :func:`process_images`."""
    from heritage_nerf.capture import CaptureOptions, process_images, process_rgbd, process_video
    from heritage_nerf.server.jobs import JobFailed

    uploads = [ctx.store.upload(u) for u in ctx.params.get("inputs", {}).get("uploads", [])]
    uploads = [u for u in uploads if u is not None]
    if not uploads:
        raise JobFailed("the project has no uploads left to process: upload photos, a video or a zip")
    out = ctx.dir / "scene"
    shutil.rmtree(out, ignore_errors=True)  # a half-written scene from before a crash
    work = ctx.dir / "work"
    shutil.rmtree(work, ignore_errors=True)
    scenes = [u for u in uploads if u["kind"] == "scene"]
    rgbd = [u for u in uploads if u["kind"] == "rgbd"]
    videos = [u for u in uploads if u["kind"] == "video"]

    def progress(step: str, done: int, total: int) -> None:
        ctx.check()
        ctx.progress(done / max(1, total), detail=step)

    opts = CaptureOptions(max_size=int(ctx.params.get("max_size", 1600)),
                          max_features=int(ctx.params.get("max_features", 8192)), frames=ctx.params.get("frames"),
                          device="cuda" if ctx.device.startswith("cuda") else "auto")
    if scenes:  # already posed: copy it (a copy, so the upload stays as it was)
        tmp = ctx.dir / ".scene.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(ctx.path(scenes[-1]["path"]), tmp)
        report = {"source": "scene", "images_in": len(list(tmp.rglob("*.png")) + list(tmp.rglob("*.jp*g"))),
                  "ok": True, "advice": []}
        (tmp / SCENE_REPORT).write_text(json.dumps(report, indent=2))
        tmp.rename(out)
    elif rgbd:
        process_rgbd(ctx.path(rgbd[-1]["path"]), out, opts, progress)
    elif videos:
        if len(videos) > 1:
            raise JobFailed(f"the project has {len(videos)} videos: a capture is one video (or photos)")
        process_video(ctx.path(videos[0]["path"]), out, opts, progress)
    else:
        images = work / "images"
        images.mkdir(parents=True)
        for u in uploads:
            if u["kind"] == "image":
                src = ctx.path(u["path"])
                try:
                    (images / src.name).hardlink_to(src)
                except OSError:
                    shutil.copy2(src, images / src.name)
        process_images(images, out, opts, progress)
    shutil.rmtree(work, ignore_errors=True)
    if (out / SCENE_REPORT).is_file():
        ctx.artifact("capture_report", out / SCENE_REPORT)
    ctx.artifact("scene", out)
    return {"scene": _rel(ctx, out)}


# ---------------------------------------------------------------------------------- train
def run_train(ctx) -> dict:
    """Scene -> training run (``run/``), checkpointing every ``cfg.checkpoint_minutes``; resumes
    from the checkpoint a crashed or stopped attempt left."""
    from heritage_nerf.server.preview import LOG_EVERY, LivePreview
    from heritage_nerf.training import RunError, train
    from heritage_nerf.training import events as ev

    scene = _input(ctx, "process", "scene")
    run = ctx.dir / "run"
    p = ctx.params
    live = LivePreview(lambda: ctx.channel.take_preview_request(ctx.job["id"]), ctx.publish)
    state = {"stop_sent": False, "published": 0.0}

    def sink(e) -> None:
        if isinstance(e, ev.Progress):
            live.tick(e.step)
            ctx.progress(e.fraction, e.step, e.eta)
            now = time.monotonic()
            if now - state["published"] >= 0.2 or e.fraction >= 1.0:
                state["published"] = now
                ctx.publish({"type": "progress", "step": e.step, "total_steps": e.total_steps, "stage": e.stage,
                             "fraction": e.fraction, "elapsed": e.elapsed,
                             "eta": None if math.isnan(e.eta) else e.eta, "loss": e.loss, "psnr": e.psnr,
                             **live.stats()})
            if ctx.stop_reason() and not state["stop_sent"]:
                state["stop_sent"] = True
                raise KeyboardInterrupt  # the trainer saves a checkpoint and returns
        elif isinstance(e, ev.Started):
            ctx.publish({"type": "started", "step": e.step, "total_steps": e.total_steps, "device": e.device,
                         "resumed": e.step > 0})
        elif isinstance(e, ev.StageChanged):
            ctx.publish({"type": "train_stage", "stage": e.stage, "step": e.step, "description": e.description})
        elif isinstance(e, ev.CheckpointSaved):
            ctx.publish({"type": "checkpoint", "step": e.step})
        elif isinstance(e, ev.Finished):
            ctx.publish({"type": "finished", "step": e.step, "elapsed": e.elapsed, "interrupted": e.interrupted})

    overrides = {"checkpoint_minutes": float(p.get("checkpoint_minutes", ctx.runner.cfg.checkpoint_minutes)),
                 "log_every": LOG_EVERY}
    kw = dict(sink=sink, device=ctx.device, on_trainer=live.attach)
    summary = None
    if (run / "config.json").exists():
        try:
            summary = train(scene, run, resume=True, **kw)
        except RunError:  # a run dir without a checkpoint: the crash came before the first save
            shutil.rmtree(run)
    if summary is None:
        summary = train(scene, run, preset=p.get("preset", "fast"), minutes=p.get("minutes"),
                        steps=p.get("steps"), downscale=int(p.get("downscale", 1)), overrides=overrides, **kw)
    if summary.get("interrupted"):
        ctx.check()  # cancel / shutdown: JobStopped
        from heritage_nerf.server.jobs import JobStopped

        raise JobStopped("shutdown")  # stopped from outside (a signal): run it again later
    if (run / "metrics.jsonl").is_file():
        ctx.artifact("metrics", run / "metrics.jsonl")
    ctx.artifact("run", run)
    return {"run": _rel(ctx, run), "scene": _rel(ctx, scene), "step": int(summary["step"]),
            "elapsed": float(summary["elapsed"]), "previews": live.stats()}


# ---------------------------------------------------------------------------------- bake
def run_bake(ctx) -> dict:
    """Run -> browser asset (``asset/``)."""
    from heritage_nerf.bake import bake_run

    run = _input(ctx, "train", "run")
    out = ctx.dir / "asset"

    def progress(phase: str, done: int, total: int) -> None:
        ctx.check()
        ctx.progress(done / max(1, total), detail=phase)

    views = ctx.params.get("bake_views")
    report = bake_run(run, out, progress=progress, device=ctx.device, force=True,
                      **({} if views is None else {"extra_views": int(views)}))
    ctx.artifact("asset", out)
    return {"asset": _rel(ctx, out), "bytes": int(sum(report.bytes.values())), "pages": report.pages}


# ---------------------------------------------------------------------------------- render
def default_path(scene_dir: Path, asset_dir: Path, seconds: float, fps: float, size: int):
    """An orbit around the asset's cube at the training cameras' typical height and distance."""
    from heritage_nerf.bake.manifest import read_manifest
    from heritage_nerf.data import load_scene
    from heritage_nerf.render.camera_path import orbit_path

    centre = np.asarray(read_manifest(asset_dir)["cube"]["centre"], np.float64)
    scene = load_scene(scene_dir, "train", 1)
    pos = scene.c2w[:, :3, 3].double().numpy() - centre
    up = np.array([0.0, 0.0, 1.0])
    elevation = float(np.median(pos @ up))
    radius = float(np.median(np.linalg.norm(pos - np.outer(pos @ up, up), axis=1)))
    fy = float(scene.intrinsics[0, 1])
    fov = math.degrees(2 * math.atan(scene.height / (2 * fy)))
    return orbit_path(centre, max(radius, 1e-3), elevation, seconds=seconds, fps=fps, fov_y=fov,
                      width=size, height=size)


def run_render(ctx) -> dict:
    """Asset + camera path (the job's ``camera_path``, or an orbit) -> ``video.mp4``."""
    from heritage_nerf.render.video import render_path_video

    asset = _input(ctx, "bake", "asset")
    p = ctx.params
    size = int(p.get("video_size", 256)) // 2 * 2
    if p.get("camera_path"):
        path = p["camera_path"]
    else:
        scene = _input(ctx, "train", "scene")
        path = default_path(scene, asset, float(p.get("video_seconds", 2.0)), float(p.get("video_fps", 12)), size)
    out = ctx.dir / "video.mp4"

    def progress(done: int, total: int) -> None:
        ctx.check()
        ctx.progress(done / max(1, total), step=done)

    given = isinstance(path, dict) and path.get("width")
    info = render_path_video(asset, path, out, width=None if given else size, height=None if given else size,
                             progress=progress, device=ctx.torch_device())
    ctx.artifact("video", out)
    return {"video": _rel(ctx, out), "frames": info["frames"], "width": info["width"], "height": info["height"]}
