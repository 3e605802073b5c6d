"""Checkpoints: one tensor file plus a JSON summary, each written atomically.

``RUN_DIR/checkpoint/state.pt`` holds the model, optimiser and RNG state; ``meta.json`` the
step, stage, elapsed time and config, readable without torch. Both are written to a temporary
file in the same directory and moved into place with ``os.replace``, so an interrupted save
leaves the previous checkpoint intact -- never a half-written one.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import torch

STATE = "state.pt"
META = "meta.json"


def atomic_write_bytes(path: Path, write) -> None:
    """Call ``write(file)`` on a temp file next to ``path``, then move it over ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save(ckpt_dir: Path, state: dict, meta: dict) -> Path:
    """Write ``state`` (tensors) and ``meta`` (JSON-able) into ``ckpt_dir``."""
    ckpt_dir = Path(ckpt_dir)
    atomic_write_bytes(ckpt_dir / STATE, lambda f: torch.save(state, f))
    atomic_write_bytes(ckpt_dir / META, lambda f: f.write(json.dumps(meta, indent=2).encode()))
    return ckpt_dir


def exists(ckpt_dir: Path) -> bool:
    return (Path(ckpt_dir) / STATE).is_file()


def load(ckpt_dir: Path, map_location="cpu") -> tuple[dict, dict]:
    """``(state, meta)`` of a checkpoint directory."""
    ckpt_dir = Path(ckpt_dir)
    state = torch.load(ckpt_dir / STATE, map_location=map_location, weights_only=False)
    meta = json.loads((ckpt_dir / META).read_text()) if (ckpt_dir / META).exists() else {}
    return state, meta
