"""Routes: start / list / cancel jobs, download artifacts, and the job's live WebSocket."""

from __future__ import annotations

import asyncio
import json
from typing import Literal

from fastapi import APIRouter, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse
from pydantic import BaseModel, Field

from heritage_nerf.server.deps import job_or_404, platform_of, project_or_404
from heritage_nerf.server.preview import PreviewError, parse_request
from heritage_nerf.server.queue import queue_for

router = APIRouter(prefix="/api")

# artifacts a client can download, and how (directories such as the scene or the run are internal)
DOWNLOADS = ("capture_report", "metrics", "video", "evaluation")


class JobCreate(BaseModel):
    """A job on a project. ``pipeline`` = process -> train -> bake -> evaluate -> render.

    Every setting left out is chosen from the data and the machine (server/plan.py), and the job's
    ``result.plan`` says what was chosen and why; a setting given here is kept as given.
    """

    kind: Literal["pipeline", "process", "train", "bake", "render"]
    budget: float | None = Field(None, ge=1, le=24 * 60, allow_inf_nan=False,
                                 description="target minutes for the whole job, about (default: from the number "
                                             "of photos, 10 minutes for 10)")
    preset: str | None = Field(None, description="training preset: tiny / fast / quality (default: fast on a "
                                                 "CPU, quality on a GPU)")
    minutes: float | None = Field(None, gt=0, le=24 * 60, allow_inf_nan=False,
                                  description="training wall-clock minutes (default: what the budget leaves)")
    steps: int | None = Field(None, gt=0, le=10_000_000)
    downscale: int | None = Field(None, ge=1, le=64, description="training image downscale (default: the "
                                                                 "preset's texel budget)")
    device: Literal["auto", "cpu", "cuda"] = "auto"
    max_size: int | None = Field(None, ge=64, le=8192, description="capture: longest image side (default: "
                                                                   "what fits the budget)")
    max_features: int | None = Field(None, ge=256, le=65536, description="capture: SIFT features per photo")
    frames: int | None = Field(None, ge=3, le=10000, description="capture: video / RGB-D frames to keep")
    holdout: int = Field(8, ge=0, le=100, description="capture: hold out every N-th photo for the evaluation "
                                                      "(0: none; 1 is not allowed)")
    train_on_all: bool = Field(False, description="train on the held-out photos too (the evaluation is then "
                                                  "not on unseen views)")
    bake_views: int | None = Field(None, ge=0, le=1024, description="bake: extra views around an object "
                                   "(default: the baker's; fewer bake faster)")
    camera_path: dict | None = Field(None, description="render: a camera path saved by the viewer")
    video_seconds: float = Field(2.0, gt=0, le=600, allow_inf_nan=False)
    video_fps: float = Field(12.0, gt=0, le=120, allow_inf_nan=False)
    video_size: int = Field(256, ge=16, le=4096)
    add_photos: bool = Field(False, description="pipeline: register the photos uploaded since the project's last "
                             "capture into it (same coordinate frame) and train on from its last model; the "
                             "previous asset stays until the new one scores higher on the held-out photos")
    video: bool = Field(True, description="pipeline: render the orbit video afterwards, as a render job of its "
                                          "own (the pipeline is done when the model is baked and checked)")
    checkpoint_minutes: float | None = Field(None, gt=0, le=1.0, allow_inf_nan=False,
                                             description="at most 1 (the platform's promise)")


def public_job(pf, job: dict) -> dict:
    arts, ids = {}, {}
    for a in pf.store.artifacts(job=job["id"]):
        if a["name"] in DOWNLOADS:
            ids[a["name"]] = a["id"]
        if a["name"] in DOWNLOADS:
            arts[a["name"]] = f"/api/artifacts/{a['id']}"
        elif a["name"] == "asset":
            arts["asset"] = f"/api/projects/{job['project_id']}/asset/manifest.json"
    try:
        frames = pf.channel.history(job["id"], 50)
    except Exception:  # noqa: BLE001  (the live channel down -- Redis restarting: the job's state is in the DB)
        frames = []
    last = next((e for e in reversed(frames) if e.get("type") == "preview"), None)
    return {"id": job["id"], "project_id": job["project_id"], "kind": job["kind"], "state": job["state"],
            "progress": job["progress"], "error": job["error"], "artifacts": arts, "artifact_ids": ids,
            "params": {k: v for k, v in job["params"].items() if k != "inputs"},
            "result": job["result"], "attempts": job["attempts"], "created": job["created"],
            "started": job["started"], "finished": job["finished"],
            "last_preview": None if last is None else {k: last.get(k) for k in ("step", "width", "height")}}


def _inputs(pf, pid: str, kind: str, body: JobCreate) -> dict:
    """What the job works on, resolved now (ids and data-dir paths, never client paths)."""
    store = pf.store

    def latest(name: str, what: str) -> str:
        a = store.latest_artifact(pid, name)
        if a is None:
            raise HTTPException(422, f"this project has no {what} yet: run a {what_job[name]} job first "
                                     "(or one pipeline job)")
        return a["path"]

    what_job = {"scene": "process", "run": "train", "asset": "bake"}
    if kind == "pipeline" and body.add_photos:
        from heritage_nerf.server.extend import previous_inputs

        return previous_inputs(store, pid, pf.cfg.data_dir)
    if kind in ("pipeline", "process"):
        ups = store.uploads(pid)
        if not ups:
            raise HTTPException(422, f"project {pid} has nothing uploaded: POST photos, a video or a zip to "
                                     f"/api/projects/{pid}/uploads first")
        return {"uploads": [u["id"] for u in ups]}
    if kind == "train":
        return {"scene": latest("scene", "scene")}
    if kind == "bake":
        return {"run": latest("run", "run")}
    inputs = {"asset": latest("asset", "asset")}
    if body.camera_path is None:
        inputs["scene"] = latest("scene", "scene")
    return inputs


@router.post("/projects/{pid}/jobs", tags=["jobs"])
def create_job(pid: str, body: JobCreate, request: Request):
    """Start a job; returns it (``id``, ``state`` queued). Follow it with GET /api/jobs/{id} or the
    WebSocket /api/jobs/{id}/events."""
    from heritage_nerf.training import PRESETS

    project_or_404(request, pid)
    pf = platform_of(request)
    if body.preset is not None and body.preset not in PRESETS:
        raise HTTPException(422, f"unknown preset {body.preset!r}: use one of {', '.join(PRESETS)}")
    if body.add_photos and body.kind != "pipeline":
        raise HTTPException(422, "add_photos continues a capture through a whole pipeline: use kind pipeline")
    if body.holdout == 1:
        raise HTTPException(422, "holdout 1 would hold out every photo: give 0 (none) or N >= 2 (every N-th)")
    if body.camera_path is not None:
        from heritage_nerf.render.camera_path import CameraPathError, parse_camera_path

        try:
            parse_camera_path(body.camera_path)
        except (CameraPathError, ValueError, TypeError, KeyError) as e:
            raise HTTPException(422, f"camera_path: {e} (save one from the viewer)") from None
    params = body.model_dump(exclude_none=True)
    params["inputs"] = _inputs(pf, pid, body.kind, body)
    pf.guards.check_queue(pf.store)
    job = pf.store.create_job(pid, body.kind, params, queue_for(params))
    pf.queue.enqueue(job)
    return public_job(pf, job)


@router.get("/projects/{pid}/jobs", tags=["jobs"])
def list_jobs(pid: str, request: Request):
    project_or_404(request, pid)
    pf = platform_of(request)
    return [public_job(pf, j) for j in pf.store.jobs(pid)]


@router.get("/jobs/{jid}", tags=["jobs"])
def get_job(jid: str, request: Request):
    return public_job(platform_of(request), job_or_404(request, jid))


@router.post("/jobs/{jid}/cancel", tags=["jobs"])
def cancel_job(jid: str, request: Request):
    """Cancel: a queued job at once, a running one within a heartbeat (training saves a checkpoint)."""
    job = job_or_404(request, jid)
    if job["state"] in ("done", "failed", "cancelled"):
        raise HTTPException(409, f"job {jid} is already {job['state']}: nothing to cancel")
    if job["state"] == "paused":  # nothing runs: cancelled at once
        pf = platform_of(request)
        pf.store.resume_job(jid)
        return public_job(pf, pf.store.request_cancel(jid))
    pf = platform_of(request)
    return public_job(pf, pf.store.request_cancel(jid))


@router.post("/jobs/{jid}/pause", tags=["jobs"])
def pause_job(jid: str, request: Request):
    """Pause: a queued job at once, a running one within a heartbeat (training saves a checkpoint).
    ``POST /api/jobs/{id}/resume`` continues it where it stopped."""
    job = job_or_404(request, jid)
    if job["state"] not in ("queued", "running"):
        raise HTTPException(409, f"job {jid} is {job['state']}: only a queued or running job can be paused")
    pf = platform_of(request)
    return public_job(pf, pf.store.request_pause(jid))


@router.post("/jobs/{jid}/resume", tags=["jobs"])
def resume_job(jid: str, request: Request):
    """Resume a paused, cancelled or failed job: back to the queue; its finished stages are kept and
    training continues from its last checkpoint."""
    from heritage_nerf.server.storage import RESUMABLE

    job = job_or_404(request, jid)
    pf = platform_of(request)
    if job["state"] not in RESUMABLE:
        raise HTTPException(409, f"job {jid} is {job['state']}: only a {', '.join(RESUMABLE)} job can be resumed")
    resumed = pf.store.resume_job(jid)
    if resumed is None:  # its state changed meanwhile
        raise HTTPException(409, f"job {jid} is {pf.store.job(jid)['state']} now: nothing to resume")
    pf.queue.enqueue(resumed)
    return public_job(pf, resumed)


@router.get("/artifacts/{aid}", tags=["jobs"])
def artifact(aid: str, request: Request):
    pf = platform_of(request)
    a = pf.store.artifact(aid)
    path = None if a is None else pf.cfg.data_dir / a["path"]
    if a is None or a["name"] not in DOWNLOADS or not path.is_file():
        raise HTTPException(404, f"no downloadable artifact {aid!r}: GET /api/jobs/{{id}} lists a job's artifacts")
    if path.suffix == ".json":  # reports name the files they read: no server paths to a client
        from fastapi.responses import JSONResponse

        from heritage_nerf.server.scrub import scrub_json

        body = scrub_json(json.loads(path.read_text()), [pf.cfg.data_dir])
        return JSONResponse(body, headers={"Content-Disposition": f'attachment; filename="{a["name"]}.json"'})
    return FileResponse(path, filename=f"{a['name']}{path.suffix}")


@router.websocket("/jobs/{jid}/events")
async def events(ws: WebSocket, jid: str):
    """JSON events of the job (history first), binary PNG frames after each ``preview`` event.
    Send ``{"preview": {...}, "ratio": r}`` to ask the worker for a view (see docs/server.md)."""
    pf = ws.app.state.platform
    job = pf.store.job(jid)
    await ws.accept()
    if job is None:
        await ws.send_json({"type": "error", "message": f"no job {jid!r}"})
        await ws.close(code=4404)
        return
    await ws.send_json({"type": "job", **public_job(pf, job)})
    history = pf.channel.history(jid)
    last = 0
    for ev in history:
        await ws.send_json({k: v for k, v in ev.items() if k != "frame"})
        last = ev["seq"]

    async def reader():
        while True:
            text = await ws.receive_text()
            try:
                msg = json.loads(text)
                parse_request(msg)  # refuse bad requests here, with the reason
            except (ValueError, PreviewError) as e:
                await ws.send_json({"type": "error", "message": str(e)})
                continue
            pf.channel.request_preview(jid, msg)

    async def writer():
        async for ev, frame in pf.channel.tail(jid, last):
            await ws.send_json({k: v for k, v in ev.items() if k != "frame"})
            if frame is not None:
                await ws.send_bytes(frame)

    tasks = [asyncio.create_task(reader()), asyncio.create_task(writer())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    except WebSocketDisconnect:
        pass
    finally:
        for t in tasks:
            t.cancel()
        for t in tasks:
            try:
                await t
            except (asyncio.CancelledError, WebSocketDisconnect, RuntimeError):
                pass
