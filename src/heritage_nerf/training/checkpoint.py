"""Checkpoints: one tensor file plus a JSON summary, each written atomically.

``RUN_DIR/checkpoint/state.pt`` holds the model, optimiser and RNG state; ``meta.json`` the
step, stage, elapsed time and config, readable without torch. Both are written to a temporary
file in the same directory and moved into place with ``os.replace``, so an interrupted save
leaves the previous checkpoint intact -- never a half-written one.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from heritage_nerf.files import write_atomic

STATE = "state.pt"
META = "meta.json"


def save(ckpt_dir: Path, state: dict, meta: dict) -> Path:
    """Write ``state`` (tensors) and ``meta`` (JSON-able) into ``ckpt_dir``."""
    ckpt_dir = Path(ckpt_dir)
    write_atomic(ckpt_dir / STATE, write=lambda f: torch.save(state, f))
    write_atomic(ckpt_dir / META, json.dumps(meta, indent=2).encode())
    return ckpt_dir


def exists(ckpt_dir: Path) -> bool:
    return (Path(ckpt_dir) / STATE).is_file()


def load(ckpt_dir: Path, map_location="cpu") -> tuple[dict, dict]:
    """``(state, meta)`` of a checkpoint directory."""
    ckpt_dir = Path(ckpt_dir)
    state = torch.load(ckpt_dir / STATE, map_location=map_location, weights_only=False)
    meta = json.loads((ckpt_dir / META).read_text()) if (ckpt_dir / META).exists() else {}
    return state, meta
