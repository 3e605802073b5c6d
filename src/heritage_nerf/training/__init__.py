"""Training: configuration and presets, the stage schedule, the loop, checkpoints, events.

Library entry points: :func:`train` (a run on disk, events to a sink) and :func:`load_model`.
"""

from heritage_nerf.training.config import PRESETS, TrainConfig, preset
from heritage_nerf.training.run import RunError, load_model, read_run, train

__all__ = ["PRESETS", "TrainConfig", "preset", "RunError", "load_model", "read_run", "train"]
