"""What the job runner (jobs.py) and the stages (stages.py, evaluate.py) share: the two ways a
job stops early and the helpers a stage reads its inputs with.

It imports nothing of the server, so the layer goes one way: jobs -> stages -> evaluate -> here.
"""

from __future__ import annotations

import shutil
from pathlib import Path

SCENE_REPORT = "capture_report.json"
"""The capture's report, in the scene folder it wrote."""


class JobStopped(Exception):
    """Raised inside a job to stop it (``reason``: cancel, lost, shutdown)."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


class JobFailed(Exception):
    """A job that cannot run as asked; the message is shown to the user as the job's error."""


def stage_input(ctx, stage: str, key: str) -> Path:
    """The ``key`` output of ``stage`` earlier in this job, else the one the job was created with."""
    done = ctx.result["stages"].get(stage)
    rel = done.get(key) if done else ctx.params.get("inputs", {}).get(key)
    if not rel:
        raise JobFailed(f"this job has no {key} to work on: run a {stage} job first")
    return ctx.path(rel)


def data_rel(ctx, p: Path) -> str:
    """``p`` relative to the data dir (what the job's result and the database record)."""
    return str(p.relative_to(ctx.data_dir))


def scene_labels(store, pid: str) -> dict[str, str]:
    """``{scene image name: the photo's name as uploaded}`` of the project's latest scene."""
    art = store.latest_artifact(pid, "scene")
    job = store.job(art["job_id"]) if art else None
    return dict(((job or {}).get("result") or {}).get("stages", {}).get("process", {}).get("labels") or {})


def link_photos(ctx, uploads: list[dict], folder: Path, first: int = 0) -> dict[str, str]:
    """Photo uploads into ``folder`` (hard links, else copies) named ``NNNN-<upload id>`` in the
    order of the user's file names (a camera numbers its photos in the order taken: the held-out
    1 in 8 and "the first training photo" follow that order), numbered from ``first``; returns
    ``{scene image stem: the photo's name as uploaded}``."""
    labels = {}
    photos = sorted((u for u in uploads if u["kind"] == "image"), key=lambda u: (u["name"], u["id"]))
    for rank, u in enumerate(photos):
        src = ctx.path(u["path"])
        stem = f"{first + rank:04d}-{u['id']}"
        labels[stem] = u["name"]
        try:
            (folder / f"{stem}{src.suffix}").hardlink_to(src)
        except OSError:
            shutil.copy2(src, folder / f"{stem}{src.suffix}")
    return labels


def default_path(scene_dir: Path, asset_dir: Path, seconds: float, fps: float, size: int):
    """An orbit around the asset's cube at the training cameras' typical height and distance."""
    import math

    import numpy as np

    from heritage_nerf.bake.manifest import read_manifest
    from heritage_nerf.data import load_scene
    from heritage_nerf.render.camera_path import orbit_path

    centre = np.asarray(read_manifest(asset_dir)["cube"]["centre"], np.float64)
    scene = load_scene(scene_dir, "train", 8)  # the cameras only: the smallest images will do
    pos = scene.c2w[:, :3, 3].double().numpy() - centre
    up = np.array([0.0, 0.0, 1.0])
    elevation = float(np.median(pos @ up))
    radius = float(np.median(np.linalg.norm(pos - np.outer(pos @ up, up), axis=1)))
    fy = float(scene.intrinsics[0, 1])
    fov = math.degrees(2 * math.atan(scene.height / (2 * fy)))
    return orbit_path(centre, max(radius, 1e-3), elevation, seconds=seconds, fps=fps, fov_y=fov,
                      width=size, height=size)
