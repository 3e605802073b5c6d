"""Running one job in a worker: claim, lease heartbeat, the stages, cancel, hand-back.

A job is idempotent per id. :meth:`JobRunner.run` claims it (skipped when it is not queued: done,
cancelled, or running under someone's live lease), renews the lease from a thread, and runs its
stages in order -- ``process`` -> ``train`` -> ``bake`` -> ``evaluate`` for a pipeline (whose
video then follows as a ``render`` job of its own), one of them otherwise -- at the settings of
the job's plan (server/plan.py), each stage's progress turned into fractions and ETAs by
server/progress.py. A finished stage is recorded in the job's ``result``; a re-run after a crash
skips it, and training continues from its checkpoint (``train(resume=True)``). Outputs go to
``DATA/jobs/<job id>/``.

Stopping: the heartbeat thread sees a cancel or pause request (or a lost lease); the worker's
signal handler sets ``shutdown``. Training stops through its sink (a ``KeyboardInterrupt`` the trainer
catches: it saves a checkpoint and returns); the other stages stop at their next progress call.
A cancelled job ends ``cancelled``, a paused one ``paused`` (resumed, it goes back to the queue
and continues where it stopped); one stopped by a worker shutting down goes back to ``queued``.
"""

from __future__ import annotations

import logging
import os
import shutil
import socket
import threading
import time
import traceback
from pathlib import Path

from heritage_nerf.server import stages
from heritage_nerf.server.channel import job_dir
from heritage_nerf.server.progress import StageClock, finite, job_progress
from heritage_nerf.server.queue import queue_for
from heritage_nerf.server.scrub import scrub_paths
from heritage_nerf.server.stage_base import JobFailed, JobStopped
from heritage_nerf.server.storage import Store, new_id

log = logging.getLogger("heritage_nerf.server")

__all__ = ["JobContext", "JobFailed", "JobRunner", "JobStopped"]

PIPELINE = ("process", "train", "bake", "evaluate")
"""A pipeline job's stages: done, and the viewer open, once the asset is baked and checked. Its
orbit video follows as a job of its own (:meth:`JobRunner._video_job`): a user never waits for
the video to see the model (issue 29: the video took 5 of a first capture's 14 minutes)."""
VIDEO_PARAMS = ("video_size", "video_fps", "video_seconds", "camera_path", "device")
"""What a pipeline job passes on to the video job it starts."""
KINDS = ("pipeline", "process", "train", "bake", "render")
PROGRESS_SECONDS = 0.5
"""Least time between two progress writes to the database (and ``job_progress`` events)."""


class JobContext:
    """What a stage sees of its job: paths, parameters, progress, artifacts, the stop flags."""

    def __init__(self, runner: "JobRunner", job: dict, lease: str):
        self.runner, self.job, self.lease = runner, job, lease
        self.store, self.channel = runner.store, runner.channel
        self.data_dir = runner.cfg.data_dir
        self.dir = job_dir(self.data_dir, job["id"])
        self.params = job["params"]
        self.result = dict(job["result"] or {})
        self.result.setdefault("stages", {})
        self.device = runner.device if self.params.get("device", "auto") == "auto" else self.params["device"]
        self.result.setdefault("seconds", {})
        self.cancel = threading.Event()
        self.pause = threading.Event()
        self.lost = threading.Event()
        self.ended = threading.Event()  # the job's run is over: the heartbeat thread ends
        self.names: list[str] = []  # the job's stages, in order
        self._stage = ""
        self.clock: StageClock | None = None
        self.detail: str | None = None
        self.step = 0
        self._last_db = 0.0

    # -------------------------------------------------- stopping
    def stop_reason(self) -> str | None:
        if self.lost.is_set():
            return "lost"
        if self.cancel.is_set():
            return "cancel"
        if self.pause.is_set():
            return "pause"
        if self.runner.shutdown.is_set():
            return "shutdown"
        return None

    def check(self) -> None:
        """Raise :class:`JobStopped` when the job must stop."""
        reason = self.stop_reason()
        if reason:
            raise JobStopped(reason)

    # -------------------------------------------------- reporting
    def publish(self, event: dict, frame: bytes | None = None) -> None:
        """Send a live event. Best effort: the channel down (Redis restarting) loses the event, not
        the job -- its state and progress are in the database."""
        if not self.lost.is_set():
            try:
                self.channel.publish(self.job["id"], event, frame)
            except Exception as e:  # noqa: BLE001
                log.warning("job %s: live event %s not sent (%s)", self.job["id"], event.get("type"), e)

    def begin_stage(self, name: str, phases: dict[str, float] | None = None) -> None:
        """Stage ``name`` starts: its clock runs from now, with the plan's estimate of it and the
        relative weights of its ``phases`` (in order)."""
        self._stage = name
        self.clock = StageClock(self.estimates().get(name), phases)
        self.detail, self.step = None, 0
        self.publish({"type": "stage", "stage": name, "estimate": finite(self.estimates().get(name))})
        self.emit(force=True)

    def estimates(self) -> dict:
        """Planned seconds of the job's stages (the plan's, once it is made)."""
        return dict((self.result.get("plan") or {}).get("estimates") or {})

    def phase(self, name: str, done: int, total: int, step: int | None = None) -> None:
        """Progress of a phased stage: ``done`` of ``total`` units of phase ``name``."""
        self.check()
        self.clock.phase(name, done, total)
        self.detail = name
        if step is not None:
            self.step = int(step)
        self.emit()

    def training(self, fraction: float, eta: float | None, step: int, detail: str | None = None) -> None:
        """Progress of training: its own fraction and ETA (the trainer's, by time with a budget)."""
        self.clock.report(fraction, eta)
        self.step, self.detail = int(step), detail
        self.emit()

    def snapshot(self) -> dict:
        """The job's progress as ``GET /api/jobs/{id}`` and the ``job_progress`` events show it."""
        current = self._stage if self._stage in self.names else None
        job = job_progress(self.names, current, self.clock if current else None, self.result["seconds"],
                           self.estimates())
        c = self.clock if current else None
        stage_eta = None if c is None else finite(c.remaining())
        label = self._stage if self.detail is None else f"{self._stage}: {self.detail}"
        return {"fraction": job["fraction"], "eta": job["eta"], "stage": label, "stage_name": self._stage,
                "stage_fraction": 1.0 if c is None else round(c.fraction(), 4),
                "stage_eta": None if stage_eta is None else round(stage_eta, 1),
                "detail": self.detail, "step": self.step, "stages": job["stages"]}

    def emit(self, force: bool = False) -> None:
        """Write the progress to the database and send it as a ``job_progress`` event (at most
        every :data:`PROGRESS_SECONDS`, unless ``force``)."""
        now = time.monotonic()
        if force or now - self._last_db > PROGRESS_SECONDS:
            self._last_db = now
            progress = self.snapshot()
            self.store.update_job(self.job["id"], self.lease, progress=progress)
            self.publish({"type": "job_progress", **progress})

    def artifact(self, name: str, path: Path) -> None:
        rel = os.path.relpath(path, self.data_dir)
        self.store.add_artifact(self.job["project_id"], self.job["id"], name, rel)

    def stage_done(self, name: str, info: dict) -> None:
        self.result["stages"][name] = info
        self.result["seconds"][name] = round(self.clock.elapsed(), 2) if self.clock else 0.0
        self.store.update_job(self.job["id"], self.lease, result=self.result)

    def set_plan(self, plan: dict) -> None:
        """Record (and publish) the job's plan: settings, their reasons, the stage estimates."""
        self.result["plan"] = plan
        self.store.update_job(self.job["id"], self.lease, result=self.result)
        self.publish({"type": "plan", "plan": plan})

    def torch_device(self) -> str:
        """``cpu`` or ``cuda`` (for the library calls that take no ``auto``)."""
        if self.device == "auto":
            import torch

            return "cuda" if torch.cuda.is_available() else "cpu"
        return self.device

    def path(self, rel: str) -> Path:
        """A path stored relative to the data dir (never one a client named)."""
        return self.data_dir / rel


class JobRunner:
    """Runs jobs by id in this worker process.

    Args:
        cfg: server settings (data dir, heartbeat and lease, checkpoint interval).
        store, channel, queue: the database, live channel and queue (to hand a job back).
        device: this worker's device (``auto`` / ``cpu`` / ``cuda``) for jobs that say ``auto``.
    """

    def __init__(self, cfg, store: Store, channel, queue=None, device: str = "auto"):
        self.cfg, self.store, self.channel, self.queue = cfg, store, channel, queue
        self.device = device
        self.shutdown = threading.Event()
        self.worker_id = f"{socket.gethostname()}:{os.getpid()}:{new_id()[:6]}"

    def run(self, job_id: str) -> str | None:
        """Run the job if it can be claimed; returns its final state (None: skipped)."""
        lease = f"{self.worker_id}:{new_id()[:6]}"
        job = self.store.claim_job(job_id, lease)
        if job is None:
            log.info("job %s skipped: not queued (done, cancelled or running elsewhere)", job_id)
            return None
        ctx = JobContext(self, job, lease)
        beat = threading.Thread(target=self._heartbeat, args=(ctx,), daemon=True)
        beat.start()
        state, error = "failed", None
        ctx.publish({"type": "state", "state": "running", "attempt": job["attempts"], "worker": self.worker_id})
        follow = None
        try:
            self._stages(ctx)
            follow = self._video_job(ctx)
            state = "done"
        except JobStopped as e:
            state = {"cancel": "cancelled", "pause": "paused", "shutdown": "queued", "lost": None}[e.reason]
        except KeyboardInterrupt:
            state = "queued"
            self.shutdown.set()
        except JobFailed as e:
            error = scrub_paths(str(e), [self.cfg.data_dir])
        except Exception as e:  # noqa: BLE001  (a library error: its message is the job's error)
            error = stages.user_message(e, self.cfg.data_dir)
            log.error("job %s failed:\n%s", job_id, traceback.format_exc())
        finally:
            ctx.ended.set()
            beat.join()
        if state is None:
            log.warning("job %s: lease lost (re-queued by the server); stopped without writing", job_id)
            return None
        if ctx.lost.is_set():
            return None
        ctx.publish({"type": "state", "state": state, "error": error})
        if self.store.finish_job(job_id, lease, state, error) and state == "queued" and self.queue is not None:
            self.queue.enqueue(self.store.job(job_id))  # hand it back for the next worker
        if follow is not None and self.queue is not None:
            self.queue.enqueue(follow)
        return state

    def _video_job(self, ctx: JobContext) -> dict | None:
        """After a pipeline job: its video as a ``render`` job of the project (queued; the caller
        enqueues it once this job is finished), recorded in this job's result as ``video_job``.
        The render's ETA comes from what this job measured: the reference renderer's seconds per
        megapixel on this very asset in the evaluation (``render_s_per_mpix``). None: no video
        (``"video": false``, or nothing baked)."""
        p, stages_done = ctx.params, ctx.result["stages"]
        asset = (stages_done.get("bake") or {}).get("asset")
        if ctx.job["kind"] != "pipeline" or not p.get("video", True) or not asset:
            return None
        params = {k: p[k] for k in VIDEO_PARAMS if k in p}
        inputs = {"asset": asset}
        scene = (stages_done.get("process") or {}).get("scene")
        if scene and not p.get("camera_path"):
            inputs["scene"] = scene
        params["inputs"] = inputs
        params["after"] = ctx.job["id"]
        rate = (stages_done.get("evaluate") or {}).get("render_s_per_mpix")
        if rate:
            params["render_s_per_mpix"] = rate
        job = self.store.create_job(ctx.job["project_id"], "render", params, queue_for(params))
        ctx.result["video_job"] = job["id"]
        self.store.update_job(ctx.job["id"], ctx.lease, result=ctx.result)
        ctx.publish({"type": "video_job", "id": job["id"]})
        return job

    def _heartbeat(self, ctx: JobContext) -> None:
        while not ctx.ended.wait(self.cfg.heartbeat_seconds):
            try:
                beat = self.store.heartbeat(ctx.job["id"], ctx.lease)
            except Exception:  # noqa: BLE001  (a busy database: try again next beat)
                log.exception("heartbeat failed")
                continue
            if beat is None:
                ctx.lost.set()
                return
            if beat["cancel"]:
                ctx.cancel.set()
            if beat.get("pause"):
                ctx.pause.set()

    def _stages(self, ctx: JobContext) -> None:
        kind = ctx.job["kind"]
        ctx.names = list(PIPELINE if kind == "pipeline" else (kind,))
        ctx.dir.mkdir(parents=True, exist_ok=True)
        if "plan" not in ctx.result:
            stages.make_plan(ctx)
        for name in ctx.names:
            if name in ctx.result["stages"]:
                continue  # done before a restart
            ctx.check()
            ctx.begin_stage(name, stages.PHASES.get(name))
            info = getattr(stages, f"run_{name}")(ctx)
            ctx.stage_done(name, info)
        ctx._stage = "done"
        ctx.detail = None
        ctx.step = ctx.result["stages"].get("train", {}).get("step", 0)
        ctx.emit(force=True)


def remove_job_dir(data_dir: Path, job_id: str) -> None:
    shutil.rmtree(job_dir(data_dir, job_id), ignore_errors=True)
