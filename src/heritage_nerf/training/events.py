"""Events a training run emits, and sinks that consume them.

The trainer never prints, writes logs or opens sockets: it calls ``sink(event)``. The CLI plugs
in a progress bar and a metrics file; a server can forward the same events to a browser.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Protocol

import numpy as np


@dataclass
class Started:
    """The run begins (or resumes at ``step``)."""

    total_steps: int
    budget_seconds: float | None
    step: int = 0
    num_images: int = 0
    resolution: int = 0
    device: str = "cpu"


@dataclass
class Progress:
    """Periodic state of the run."""

    step: int
    total_steps: int
    stage: int
    fraction: float
    """Fraction of the schedule done (by steps or by time, whichever is further)."""
    elapsed: float
    eta: float
    """Estimated seconds left."""
    loss: float
    psnr: float
    """Training PSNR of the model the current stage optimises (continuous in stage 1)."""
    rays: int
    hits_per_ray: float
    occupancy: float
    """Fraction of grid cells searched."""
    extra: dict = field(default_factory=dict)


@dataclass
class StageChanged:
    stage: int
    step: int
    description: str


@dataclass
class HeldOut:
    """Held-out PSNR of both models at the end of a stage (views the run never trains on)."""

    step: int
    stage: int
    """The stage that just ended (3: the end of the run)."""
    elapsed: float
    continuous: float | None
    """Mean PSNR of the continuous model (None where it was not rendered)."""
    binary: float
    """Mean PSNR of the binary (shipped) model."""
    views: int
    seconds: float
    """Time the evaluation took (not counted as training time)."""


@dataclass
class Preview:
    """A rendered preview frame (``image``: ``[H, W, 3]`` uint8; ``kind``: rgb/depth/binary)."""

    step: int
    image: np.ndarray
    kind: str = "rgb"
    view: int = 0


@dataclass
class PatchChosen:
    """The texels per quad side of the last stage and the asset (training/texels)."""

    step: int
    patch: int
    side_px: float
    """Median side of the quads the training photos see, in training pixels."""
    quads: int
    """Distinct quads seen (estimate of the asset's)."""
    asset_mb: float
    """Estimated asset size at ``patch``."""
    limit: str
    """What set it: footprint, budget, max_patch or model.patch."""
    seconds: float


@dataclass
class ModelKept:
    """The last stage lost on the held-out views: the model as it began ships instead."""

    step: int
    kept_psnr: float
    """Held-out binary PSNR of the model kept (read as the asset will be, when the stage began)."""
    last_psnr: float
    """Held-out binary PSNR of the model the last stage ended with (not shipped)."""
    views: int


@dataclass
class CheckpointSaved:
    step: int
    path: str


@dataclass
class Finished:
    step: int
    elapsed: float
    interrupted: bool = False


Event = Started | Progress | StageChanged | HeldOut | PatchChosen | ModelKept | Preview | CheckpointSaved | Finished


class Sink(Protocol):
    def __call__(self, event: Event) -> None: ...


def null_sink(event: Event) -> None:
    """Ignores everything."""


class MultiSink:
    """Forwards each event to several sinks."""

    def __init__(self, *sinks: Callable[[Event], None]):
        self.sinks = [s for s in sinks if s is not None]

    def __call__(self, event: Event) -> None:
        for s in self.sinks:
            s(event)


class MetricsFile:
    """Appends every :class:`Progress` (and start / stage / held-out / patch / finish) event as one JSON line."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)

    def __call__(self, event: Event) -> None:
        if isinstance(event, (Progress, StageChanged, HeldOut, PatchChosen, ModelKept, Finished, Started)):
            rec = {"event": type(event).__name__.lower(), **asdict(event)}
            with open(self.path, "a") as f:
                f.write(json.dumps(rec) + "\n")
