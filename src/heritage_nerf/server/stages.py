"""The job stages, each a call into the library's public API with the job's folders.

Each ``run_<stage>(ctx)`` reads its input from the stage before it in the same job (a pipeline) or
from the job's parameters (a lone job: paths the server resolved from the project's artifacts when
the job was created, relative to the data dir), writes under ``ctx.dir``, registers its artifacts
and returns what the job's ``result`` records for it. Every stage reports its progress in phases
(``ctx.phase``) or, training, as the trainer's own fraction and ETA (``ctx.training``).

The settings a stage runs with come from the job's plan (server/plan.py): :func:`make_plan` makes
it when the job starts (the capture's settings and a first split of the budget), and
:func:`replan_training` fixes the training's once the capture has measured its time and the
scene is known.
"""

from __future__ import annotations

import errno
import json
import math
import shutil
import time
from dataclasses import replace
from pathlib import Path

from heritage_nerf.server import plan as planning
from heritage_nerf.server.evaluate import run_evaluate  # noqa: F401  (a stage: ``run_evaluate``)
from heritage_nerf.server.scrub import scrub_paths
from heritage_nerf.server.stage_base import SCENE_REPORT, JobFailed, JobStopped, default_path, link_photos, scene_labels
from heritage_nerf.server.stage_base import data_rel as _rel
from heritage_nerf.server.stage_base import stage_input as _input

__all__ = ["SCENE_REPORT", "scene_labels", "run_evaluate"]
VIEWS_FILE = "views.json"
BAKE_PHASES = {"visibility": 0.75, "textures": 0.2, "write": 0.05}
"""The bake's phases and their shares of its time (the bake reports the first two)."""
PHASES = {"bake": BAKE_PHASES, "evaluate": {"views": 1.0}, "render": {"frames": 1.0}}
"""Phases of the stages whose weights do not depend on the plan (the capture's do: see the plan)."""


def _preview_request(ctx) -> dict | None:
    """The next preview request of the job, None when there is none -- or when the live channel is
    down (Redis restarting): previews are best effort, the training goes on."""
    try:
        return ctx.channel.take_preview_request(ctx.job["id"])
    except Exception:  # noqa: BLE001
        return None


def user_message(e: Exception, data_dir: Path | None = None) -> str:
    """A library error as the one line (plus advice) a user reads, without server paths."""
    if getattr(e, "errno", None) in (errno.ENOSPC, errno.EDQUOT) or "database or disk is full" in str(e):
        return ("the server's disk is full: free space (delete old projects or jobs), then resume this job "
                "(it continues from its last checkpoint)")
    text = str(e).strip() or type(e).__name__
    known = ("CaptureError", "SceneError", "RunError", "BakeError", "AssetError", "VideoError", "CameraPathError")
    text = text if type(e).__name__ in known else f"{type(e).__name__}: {text}"
    return scrub_paths(text, [data_dir] if data_dir else [])


def _machine(ctx):
    from heritage_nerf.training.auto import Machine

    return Machine.detect(ctx.torch_device())


# ---------------------------------------------------------------------------------- plan
def make_plan(ctx) -> None:
    """The job's first plan: budget, capture settings, a split of the budget over the stages."""
    p, machine = ctx.params, _machine(ctx)
    plan: dict = {"choices": [], "estimates": {}, "device": machine.device, "cpus": machine.cpus}
    uploads = [ctx.store.upload(u) for u in p.get("inputs", {}).get("uploads", [])]
    uploads = [u for u in uploads if u is not None]
    photos = [(int(u["info"].get("width", 0)), int(u["info"].get("height", 0)))
              for u in uploads if u["kind"] == "image"]
    # photos that need their camera poses found cost time; a posed scene or a lone stage does not
    n = len(photos) or (int(p.get("frames") or 100) if any(u["kind"] in ("video", "rgbd") for u in uploads) else 0)
    if "budget" in p:
        budget = float(p["budget"])
        plan["choices"].append(planning.Choice("budget", budget, "as given", True))
    else:
        budget, why = planning.default_budget(n)
        plan["choices"].append(planning.Choice("budget", budget, why if n else
                                               "about 10 minutes: give a budget to change it"))
    plan["budget_minutes"] = budget
    if "process" in ctx.names:
        if photos:
            capture, est, choices = planning.plan_capture(photos, 60 * budget, machine, max_size=p.get("max_size"),
                                                          max_features=p.get("max_features"), preset=p.get("preset"))
            plan["phases"] = {"process": _capture_phases(len(photos), photos, capture, machine)}
        else:  # a video, RGB-D frames or a posed scene: the capture's own defaults
            capture = {"max_size": p.get("max_size", 1600), "max_features": p.get("max_features", 8192),
                       "matcher": None}
            est, choices = (5.0 if any(u["kind"] == "scene" for u in uploads) else None), []
        plan["capture"] = capture
        plan["choices"] += choices
        plan["estimates"]["process"] = est
    if "train" in ctx.names:
        spent = plan["estimates"].get("process") or 0.0
        own = planning.first_preset_minutes(p.get("preset") or ("quality" if machine.device == "cuda" else "fast"))
        t = p.get("minutes") or (None if p.get("steps") else max(
            planning.MIN_TRAIN_MINUTES, (60 * budget - spent) / 60 / (1 + planning.BAKE_SHARE) * 0.85)
            if "process" in ctx.names or "budget" in p else own)
        plan["estimates"]["train"] = None if t is None else 60.0 * t
        plan["train_minutes"] = t
    rest = planning.after_training_seconds(plan["estimates"].get("train") or 0.0, max(1, n // 8), 400, 300,
                                           _frames(p), int(p.get("video_size", 256)), machine)
    for name in ("bake", "evaluate", "render"):
        if name in ctx.names:
            known = name != "bake" or plan["estimates"].get("train") is not None
            plan["estimates"][name] = rest[name] if known else None
    if "render" in ctx.names and p.get("render_s_per_mpix"):  # measured on this asset (a pipeline's video)
        w, h = _video_size(p)
        plan["estimates"]["render"] = planning.video_seconds(_frames(p), w, h, float(p["render_s_per_mpix"]))
    ctx.set_plan(_plan_json(plan))


def _capture_phases(n: int, photos, capture: dict, machine) -> dict:
    """Planned seconds of the capture's phases (images, features, matching, mapping, ...)."""
    w, h = max(p[0] for p in photos), max(p[1] for p in photos)
    return planning.capture_phases(n, w, h, capture["max_size"], capture["max_features"], capture["matcher"], machine)


def _frames(p: dict) -> int:
    path = p.get("camera_path")
    if path:
        return int(round(float(path.get("duration", 0)) * float(path.get("fps", 0))))
    return int(round(float(p.get("video_seconds", 2.0)) * float(p.get("video_fps", 12))))


def _video_size(p: dict) -> tuple[int, int]:
    """``(width, height)`` of the job's video: its camera path's, else ``video_size`` square."""
    path, size = p.get("camera_path") or {}, int(p.get("video_size", 256)) // 2 * 2
    return int(path.get("width") or size), int(path.get("height") or size)


def _plan_json(plan: dict) -> dict:
    out = dict(plan)
    out["choices"] = [c if isinstance(c, dict) else planning.choices_json([c])[0] for c in plan["choices"]]
    return json.loads(json.dumps(out, default=str))


def replan_training(ctx, scene: Path) -> dict:
    """Training settings for the captured ``scene``: what the budget leaves after the stages so
    far (their measured seconds), through the training rule (training/auto.py)."""
    from heritage_nerf.training.auto import peek_scene

    p, plan = ctx.params, dict(ctx.result.get("plan") or {})
    machine = _machine(ctx)
    n_all, w, h = peek_scene(scene)
    n_train, n_test = split_counts(scene, n_all)
    budget = float(plan.get("budget_minutes") or planning.default_budget(n_all)[0])
    spent = sum(ctx.result["seconds"].values()) + (ctx.clock.elapsed() if ctx.clock else 0.0)
    settings, est, choices = planning.plan_training(
        n_train, n_test, w, h, 60 * budget - spent, machine, frames=_frames(p),
        video_size=int(p.get("video_size", 256)),
        preset=p.get("preset"), downscale=p.get("downscale"), minutes=p.get("minutes"), steps=p.get("steps"),
        later=tuple(n for n in ctx.names if n in ("bake", "evaluate", "render")),
        budgeted="process" in ctx.names or "budget" in p)
    names = {c.name for c in choices}
    plan["choices"] = [c for c in plan.get("choices", []) if c["name"] not in names] + planning.choices_json(choices)
    plan["training"] = settings
    plan["train_minutes"] = settings["minutes"]
    plan["views"] = {"train": n_train, "held_out": n_test}
    plan["estimates"] = {**plan.get("estimates", {}),
                         "train": None if settings["minutes"] is None else 60.0 * settings["minutes"],
                         **{k: v for k, v in est.items() if k in ctx.names}}
    ctx.set_plan(_plan_json(plan))
    return settings


def split_counts(scene: Path, n_all: int) -> tuple[int, int]:
    """``(training, held-out)`` image counts of a scene: its lists, else the loader's 1-in-8 rule."""
    t = scene / "transforms.json"
    if t.is_file():
        d = json.loads(t.read_text())
        if d.get("test_filenames") is not None and d.get("train_filenames") is not None:
            return len(d["train_filenames"]), len(d["test_filenames"])
    test = (n_all + 7) // 8
    return n_all - test, test


# ---------------------------------------------------------------------------------- process
def run_process(ctx) -> dict:
    """Uploads -> posed scene (``scene/``): a posed scene zip is taken as it is, an RGB-D zip goes
    to :func:`process_rgbd`, one video to :func:`process_video`, photos to :func:`process_images`;
    1 in 8 images is held out for the evaluation unless the job says otherwise."""
    from heritage_nerf.capture import CaptureOptions, process_images, process_rgbd, process_video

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
    cap = (ctx.result.get("plan") or {}).get("capture") or {}
    p = ctx.params
    weights = ((ctx.result.get("plan") or {}).get("phases") or {}).get("process")
    if weights and ctx.clock is not None and not ctx.clock.phases:
        ctx.clock.phases, ctx.clock.order = dict(weights), list(weights)

    def progress(step: str, done: int, total: int) -> None:
        ctx.phase(step, done, total)

    opts = CaptureOptions(max_size=int(cap.get("max_size") or p.get("max_size", 1600)),
                          max_features=int(cap.get("max_features") or p.get("max_features", 8192)),
                          matcher=cap.get("matcher"), frames=p.get("frames"),
                          holdout=int(p.get("holdout", 8)), train_on_all=bool(p.get("train_on_all", False)),
                          device="cuda" if ctx.device.startswith("cuda") else "auto")
    labels: dict[str, str] = {}  # scene image name -> the photo's name as uploaded
    if scenes:  # already posed: copy it (a copy, so the upload stays as it was)
        tmp = ctx.dir / ".scene.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(ctx.path(scenes[-1]["path"]), tmp)
        report = {"source": "scene", "images_in": len(list(tmp.rglob("*.png")) + list(tmp.rglob("*.jp*g"))),
                  "ok": True, "advice": []}
        (tmp / SCENE_REPORT).write_text(json.dumps(report, indent=2))
        ctx.phase("copy", 1, 1)
        tmp.rename(out)
    elif rgbd:
        process_rgbd(ctx.path(rgbd[-1]["path"]), out, opts, progress)
    elif videos:
        if len(videos) > 1:
            raise JobFailed(f"the project has {len(videos)} videos: a capture is one video (or photos)")
        process_video(ctx.path(videos[0]["path"]), out, opts, progress)
    elif (p.get("inputs") or {}).get("previous"):  # photos added to the last capture (server/extend)
        from heritage_nerf.server.extend import process_more

        labels = process_more(ctx, uploads, out, replace(opts, keep_database=True), progress)
    else:
        images = work / "images"
        images.mkdir(parents=True)
        labels = link_photos(ctx, uploads, images)
        # the COLMAP database stays with the scene: photos added later are registered into it
        process_images(images, out, replace(opts, keep_database=True), progress)
    shutil.rmtree(work, ignore_errors=True)
    if (out / SCENE_REPORT).is_file():
        ctx.artifact("capture_report", out / SCENE_REPORT)
    ctx.artifact("scene", out)
    return {"scene": _rel(ctx, out), "labels": labels}


# ---------------------------------------------------------------------------------- train
def run_train(ctx) -> dict:
    """Scene -> training run (``run/``) at the plan's settings, checkpointing every
    ``cfg.checkpoint_minutes``; resumes from the checkpoint a stopped or crashed attempt left."""
    from heritage_nerf.server.preview import LOG_EVERY, LivePreview
    from heritage_nerf.training import RunError, train
    from heritage_nerf.training import events as ev

    scene = _input(ctx, "process", "scene")
    run = ctx.dir / "run"
    p = ctx.params
    resuming = (run / "config.json").exists()
    settings = (ctx.result.get("plan") or {}).get("training")
    if settings is None or not resuming:
        settings = replan_training(ctx, scene)
    live = LivePreview(lambda: _preview_request(ctx), ctx.publish, scene=scene,
                       downscale=settings["downscale"])
    state = {"stop_sent": False, "published": 0.0, "stage": ""}
    stage_names = {0: "carving", 1: "continuous opacity", 2: "continuous + binary", 3: "binary, fine-tuning"}

    def sink(e) -> None:
        if isinstance(e, ev.Progress):
            live.tick(e.step)
            eta = None if e.eta is None or not math.isfinite(e.eta) else e.eta
            ctx.training(e.fraction, eta, e.step, stage_names.get(e.stage, str(e.stage)))
            now = time.monotonic()
            if now - state["published"] >= 0.2 or e.fraction >= 1.0:
                state["published"] = now
                ctx.publish({"type": "progress", "step": e.step, "total_steps": e.total_steps, "stage": e.stage,
                             "fraction": e.fraction, "elapsed": e.elapsed, "eta": eta, "loss": e.loss,
                             "psnr": e.psnr, "budget_seconds": None if not settings.get("minutes") else
                             60.0 * settings["minutes"], **live.stats()})
            if ctx.stop_reason() and not state["stop_sent"]:
                state["stop_sent"] = True
                raise KeyboardInterrupt  # the trainer saves a checkpoint and returns
        elif isinstance(e, ev.Started):
            ctx.publish({"type": "started", "step": e.step, "total_steps": e.total_steps, "device": e.device,
                         "resumed": e.step > 0, "budget_seconds": e.budget_seconds})
        elif isinstance(e, ev.StageChanged):
            ctx.publish({"type": "train_stage", "stage": e.stage, "step": e.step, "description": e.description})
        elif type(e).__name__ == "HeldOut":  # held-out PSNR at a training stage's end (views never trained on)
            ctx.publish({"type": "held_out", "step": e.step, "stage": e.stage, "continuous": e.continuous,
                         "binary": e.binary, "views": e.views, "seconds": e.seconds})
        elif isinstance(e, ev.ModelKept):  # the last stage lost on the held-out photos: the earlier model ships
            ctx.publish({"type": "model_kept", "step": e.step, "kept_psnr": e.kept_psnr, "last_psnr": e.last_psnr,
                         "views": e.views})
        elif isinstance(e, ev.CheckpointSaved):
            ctx.publish({"type": "checkpoint", "step": e.step})
        elif isinstance(e, ev.Finished):
            ctx.publish({"type": "finished", "step": e.step, "elapsed": e.elapsed, "interrupted": e.interrupted})

    overrides = {"checkpoint_minutes": float(p.get("checkpoint_minutes", ctx.runner.cfg.checkpoint_minutes)),
                 "log_every": LOG_EVERY}
    kw = dict(sink=sink, device=ctx.device, on_trainer=live.attach)
    summary = None
    if resuming:
        try:
            summary = train(scene, run, resume=True, **kw)
        except RunError as e:  # no checkpoint (the crash came before the first save) or a damaged one
            if "damaged" in str(e):
                ctx.publish({"type": "warning", "message": user_message(e, ctx.data_dir) + " -- training again "
                             "from the start"})
            shutil.rmtree(run)
    if summary is None:
        previous = ((p.get("inputs") or {}).get("previous") or {}).get("run")
        init_from = ctx.path(previous) if previous and ctx.path(previous).is_dir() else None  # photos added
        summary = train(scene, run, preset=settings["preset"], minutes=settings["minutes"], steps=p.get("steps"),
                        downscale=int(settings["downscale"]), overrides=overrides, init_from=init_from, **kw)
    if summary.get("interrupted"):
        ctx.check()  # cancel / pause / shutdown: JobStopped

        raise JobStopped("shutdown")  # stopped from outside (a signal): run it again later
    if (run / "metrics.jsonl").is_file():
        ctx.artifact("metrics", run / "metrics.jsonl")
    ctx.artifact("run", run)
    return {"run": _rel(ctx, run), "scene": _rel(ctx, scene), "step": int(summary["step"]),
            "elapsed": float(summary["elapsed"]), "previews": live.stats(), "downscale": int(settings["downscale"]),
            "preset": settings["preset"], "kept": summary.get("kept"),
            "started_from": _started_from(ctx, run)}


def _started_from(ctx, run: Path) -> str | None:
    """The previous run this one started from (photos added), as its config records it."""
    rec = json.loads((run / "config.json").read_text()).get("init_from") if (run / "config.json").is_file() else None
    if not rec:
        return None
    try:
        return _rel(ctx, Path(rec["run"]))
    except ValueError:
        return rec["run"]


# ---------------------------------------------------------------------------------- bake
def run_bake(ctx) -> dict:
    """Run -> browser asset (``asset/``), with the scene's cameras as ``views.json`` beside it
    (the viewer opens at the first training camera and lists the others)."""
    from heritage_nerf.bake import bake_run
    from heritage_nerf.capture.views import write_views
    from heritage_nerf.training import read_run

    run = _input(ctx, "train", "run")
    out = ctx.dir / "asset"

    def progress(phase: str, done: int, total: int) -> None:
        ctx.phase(phase, done, total)

    views = ctx.params.get("bake_views")
    report = bake_run(run, out, progress=progress, device=ctx.device, force=True,
                      **({} if views is None else {"extra_views": int(views)}))
    ctx.phase("write", 0, 1)
    info = read_run(run)
    labels = scene_labels(ctx.store, ctx.job["project_id"])
    try:
        write_views(out, info.data, info.downscale, kind=info.kind, labels=labels)
    except (OSError, ValueError) as e:  # the asset works without: the viewer frames it instead
        ctx.publish({"type": "warning", "message": f"no views.json for the viewer: {scrub_paths(str(e))}"})
    weak = _write_weak_regions(ctx, out, info, labels)
    ctx.phase("write", 1, 1)
    ctx.artifact("asset", out)
    return {"asset": _rel(ctx, out), "bytes": int(sum(report.bytes.values())), "pages": report.pages,
            "weak_regions": weak}


def _write_weak_regions(ctx, out: Path, info, labels: dict | None) -> int | None:
    """The asset's weakly seen regions written beside it (measure/weak_list.py: the list and a
    thumbnail each); their number, or None (with a warning) when there is nothing to compute them
    from (no evidence map, no training cameras)."""
    from heritage_nerf.data import SceneError
    from heritage_nerf.measure.evidence import EvidenceError
    from heritage_nerf.measure.weak_list import write_weak_regions

    try:
        return len(write_weak_regions(out, info.data, info.downscale, labels)["regions"])
    except (EvidenceError, SceneError, OSError, ValueError) as e:
        ctx.publish({"type": "warning", "message": f"no weak-region list: {scrub_paths(str(e))}"})
        return None


# ---------------------------------------------------------------------------------- render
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
        ctx.phase("frames", done, total, step=done)

    given = isinstance(path, dict) and path.get("width")
    info = render_path_video(asset, path, out, width=None if given else size, height=None if given else size,
                             progress=progress, device=ctx.torch_device())
    ctx.artifact("video", out)
    return {"video": _rel(ctx, out), "frames": info["frames"], "width": info["width"], "height": info["height"]}
