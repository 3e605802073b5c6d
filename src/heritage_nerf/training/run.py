"""Training runs on disk: the library entry points that the CLI and a server call.

A run directory holds ``config.json`` (what was trained on, with which configuration),
``checkpoint/`` (see training/checkpoint.py) and ``metrics.jsonl`` (one JSON line per event).
"""

from __future__ import annotations

import json
import pickle
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from heritage_nerf.data import SceneError, load_scene
from heritage_nerf.data.transforms import KINDS as SCENE_KINDS
from heritage_nerf.files import write_atomic
from heritage_nerf.models.feature_mesh import FeatureMesh
from heritage_nerf.models.space import BoxSpace, space_from_dict
from heritage_nerf.training import checkpoint
from heritage_nerf.training import events as ev
from heritage_nerf.training.config import TrainConfig
from heritage_nerf.training.config import preset as get_preset
from heritage_nerf.training.trainer import Trainer

RUN_FORMAT = 1


class RunError(ValueError):
    """A run directory cannot be used as asked; the message says what to do."""


def machine_info(dev: torch.device) -> dict:
    """The machine a run trains on, for its paradata (recorded in ``config.json``)."""
    import os
    import platform

    info = {"system": platform.platform(), "machine": platform.machine(), "processor": platform.processor() or None,
            "cpu_count": os.cpu_count(), "torch_threads": torch.get_num_threads(), "device": str(dev),
            "python": platform.python_version(), "torch": torch.__version__}
    if dev.type == "cuda":
        info["gpu"] = torch.cuda.get_device_name(dev)
    return info


def resolve_device(device: str = "auto") -> torch.device:
    """``auto`` -> CUDA when available, else CPU; ``cuda`` without a GPU is an error."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise RunError("--device cuda asked for, but no CUDA device is available (use --device cpu)")
    if device not in ("cpu",) and not device.startswith("cuda"):
        raise RunError(f"unknown device {device!r}: use auto, cpu or cuda")
    return torch.device(device)


@dataclass
class RunInfo:
    """What ``config.json`` records."""

    path: Path
    config: TrainConfig
    data: str
    downscale: int
    preset: str
    kind: str | None = None
    """The scene kind the run was trained as, when it was overridden (None: the scene's own)."""

    @property
    def checkpoint_dir(self) -> Path:
        return self.path / "checkpoint"


def read_run(run_dir: str | Path) -> RunInfo:
    """Parse ``RUN_DIR/config.json`` (``RunError`` if it is not a run directory)."""
    run_dir = Path(run_dir)
    cfg_path = run_dir / "config.json"
    if not cfg_path.is_file():
        raise RunError(f"{run_dir} is not a training run (no config.json); train one with hnerf train")
    try:
        d = json.loads(cfg_path.read_text())
        return RunInfo(run_dir, TrainConfig.from_dict(d["train"]), d["data"]["path"],
                       int(d["data"].get("downscale", 1)), d.get("preset", ""), d["data"].get("kind"))
    except (KeyError, ValueError, TypeError) as e:
        raise RunError(f"{cfg_path} is unreadable ({e}); it was not written by this version of hnerf")


def train(data: str | Path, out: str | Path, *, preset: str = "fast", minutes: float | None = None,
          steps: int | None = None, downscale: int = 1, device: str = "auto", resume: bool = False,
          sink=None, overrides: dict | None = None, on_trainer=None, kind: str | None = None,
          init_from: str | Path | None = None) -> dict:
    """Train a feature mesh on the scene at ``data``, writing the run to ``out``.

    Args:
        data: scene directory (any format :func:`heritage_nerf.data.load_scene` reads).
        out: run directory; created only once the scene has loaded.
        preset: ``tiny`` / ``fast`` / ``quality`` (ignored on resume: the saved config is used).
        minutes, steps: budget of the whole schedule (override the preset's).
        downscale: integer image downscale at load time.
        device: ``auto`` / ``cpu`` / ``cuda``.
        resume: continue the run in ``out`` from its checkpoint.
        sink: receives training events (progress, stages, checkpoints); None = quiet.
        overrides: extra :class:`TrainConfig` fields (``{"model": {...}}`` for model ones).
        kind: override the scene's kind (``object`` / ``unbounded`` / ``forward`` / ``room``),
            which decides the scene space (models/space.space_for_scene); None = the scene's own.
        on_trainer: called once with the :class:`Trainer` (built, and resumed if asked) before the
            loop starts, so that a caller's sink can render previews of the live model between
            steps (the platform server does); None = nothing.
        init_from: a previous run of the same capture (photos added with ``hnerf process
            --add-to``) whose model this run starts from (training/warm); its model shape is
            used, so its preset's. Ignored on resume (the checkpoint has the model).

    Returns: the trainer's summary (step, elapsed seconds, interrupted, last stats).
    """
    out = Path(out)
    dev = resolve_device(device)
    if resume:
        info = read_run(out)
        if not checkpoint.exists(info.checkpoint_dir):
            raise RunError(f"{out} has no checkpoint to resume from; start it again without --resume")
        cfg, data, downscale, preset = info.config, info.data, info.downscale, info.preset
    else:
        if checkpoint.exists(out / "checkpoint") or (out / "config.json").exists():
            raise RunError(f"{out} already holds a run: use --resume to continue it, or choose another --out")
        try:
            cfg = get_preset(preset)
        except KeyError as e:
            raise RunError(str(e.args[0]))
        if minutes is not None:
            cfg.minutes = minutes
        if steps is not None:
            cfg.steps = steps
            if minutes is None:
                cfg.minutes = None  # an explicit step count alone decides the schedule
        if overrides:
            d = json.loads(cfg.to_json())
            model = d.pop("model")
            model.update(overrides.pop("model", {}))
            d.update(overrides)
            cfg = TrainConfig.from_dict({**d, "model": model})
    if resume:
        kind = info.kind
    elif kind is not None and kind not in SCENE_KINDS:
        raise RunError(f"unknown scene kind {kind!r}: use one of {', '.join(SCENE_KINDS)}")
    prev = None
    if init_from is not None and not resume:
        prev_model, prev_info, prev_meta, prev_extra = load_model(init_from, str(dev))
        cfg.model = prev_info.config.model  # the weights decide the shape
        prev = (prev_model, prev_extra["background"],
                {"run": str(Path(init_from).resolve()), "steps": int(prev_meta.get("step", 0))})
    scene = load_scene(data, "train", downscale)  # raises SceneError before anything is written
    if scene.num_images == 0:
        raise SceneError(f"{data}: no training images")
    if kind:
        scene.kind = kind
    if prev is not None:  # checked before anything is written
        from heritage_nerf.models.space import space_for_scene
        from heritage_nerf.training.warm import same_space

        if not same_space(prev[0].space.to_dict(), space_for_scene(scene, cfg.model).to_dict()):
            raise RunError(f"cannot start from {init_from}: its model was trained in another scene box or grid "
                           "than this scene's (photos can only continue a model of the same capture: hnerf "
                           "process --add-to)")
    out.mkdir(parents=True, exist_ok=True)
    if not resume:
        record = {"format": RUN_FORMAT, "preset": preset, "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
                  "data": {"path": str(Path(data).resolve()), "downscale": downscale, "kind": kind},
                  "train": json.loads(cfg.to_json()), "machine": machine_info(dev)}
        if prev is not None:
            record["init_from"] = prev[2]
        write_atomic(out / "config.json", json.dumps(record, indent=2).encode())
    metrics = ev.MetricsFile(out / "metrics.jsonl")
    sinks = ev.MultiSink(metrics, sink)

    def save(tr: Trainer) -> None:
        path = checkpoint.save(out / "checkpoint", tr.state_dict(),
                               {"step": tr.step, "elapsed": tr.elapsed, "stage": tr.stage,
                                "finished": tr.done(), "device": str(tr.device),
                                "scene_box": scene.scene_box.tolist(), "images": scene.num_images,
                                "space": tr.model.space.to_dict()})
        sinks(ev.CheckpointSaved(tr.step, str(path)))

    holdout = None
    if cfg.holdout_views > 0:
        try:  # views never trained on, for the held-out PSNR at each stage's end
            holdout = load_scene(data, "test", downscale)
        except SceneError:
            holdout = None
        if holdout is not None and holdout.num_images == 0:
            holdout = None
    trainer = Trainer(scene, cfg, dev, sinks, save, holdout=holdout)
    if prev is not None:
        from heritage_nerf.training.warm import warm_start

        warm_start(trainer, prev[0], prev[1])
    if resume:
        try:
            state, _ = checkpoint.load(out / "checkpoint", map_location=dev)
        except (OSError, RuntimeError, EOFError, ValueError, pickle.UnpicklingError) as e:  # damaged / cut short
            raise RunError(f"the checkpoint of {out} is damaged ({type(e).__name__}: {str(e)[:80]}): delete "
                           "its checkpoint folder to train again from the start") from None
        trainer.load_state_dict(state)
    if on_trainer is not None:
        on_trainer(trainer)
    return trainer.run()


def load_model(run_dir: str | Path, device: str = "auto") -> tuple[FeatureMesh, RunInfo, dict, dict]:
    """The trained model of a run: ``(model, info, checkpoint meta, extra state)``; extra has
    ``background`` (the learned or fixed background colour, ``[3]``)."""
    info = read_run(run_dir)
    dev = resolve_device(device)
    if not checkpoint.exists(info.checkpoint_dir):
        raise RunError(f"{run_dir} has no checkpoint yet (training never saved one)")
    state, meta = checkpoint.load(info.checkpoint_dir, map_location=dev)
    sd = state["model"]
    if "space" in state:
        space = space_from_dict(state["space"])
    else:  # runs saved before scene spaces: an affine cube
        space = BoxSpace(sd["centre"].cpu(), float(sd["half_size"]), info.config.model.resolution)
    model = FeatureMesh(info.config.model, space=space)
    if sd["frozen_table"].shape[0] > 0:
        model.frozen_table = torch.empty_like(sd["frozen_table"])
        if "frozen_fine" in sd:
            model.frozen_fine = torch.empty_like(sd["frozen_fine"])
    model.carve = torch.empty_like(sd["carve"])
    model.occupancy_binary = torch.empty_like(sd["occupancy_binary"])
    sd.setdefault("quad_binary", torch.zeros(0, dtype=torch.bool))  # runs saved before it existed
    sd.setdefault("_extra_state", {"patch": info.config.model.patch})  # saved before the patch moved
    model.quad_binary = torch.empty_like(sd["quad_binary"])
    for name in ("texture_mlp", "colour_mlp"):  # runs saved before the continuous snapshot existed
        if not any(k.startswith(f"snap_{name}.") for k in sd):
            sd.update({f"snap_{k}": v for k, v in sd.items() if k.startswith(f"{name}.")})
    model.load_state_dict(sd)
    model.requires_grad_(False)
    model.to(dev).eval()
    extra = {"background": torch.sigmoid(state["bg_logit"].float())}
    return model, info, meta, extra
