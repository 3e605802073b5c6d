"""Checkpoints: one tensor file plus a JSON summary, saved and replaced as one unit.

``RUN_DIR/checkpoint/state.pt`` holds the model, optimiser and RNG state; ``meta.json`` the
step, stage, elapsed time and config, readable without torch. The two belong together: a
``state.pt`` of step 900 beside a ``meta.json`` of step 600 would resume with the wrong
schedule and report the wrong step. So a save never writes into the live folder:

1. both files go into a new sibling folder ``.checkpoint.new-*`` (each fsynced);
2. the live folder is renamed to ``.checkpoint.old-*`` (atomic);
3. the new folder is renamed to ``checkpoint`` (atomic);
4. the old one is deleted.

A crash (kill -9, power) at any point leaves a whole checkpoint: before step 3 the previous
one (``checkpoint``, or ``.checkpoint.old-*`` after step 2, which :func:`recover` puts back),
after it the new one. :func:`recover` runs before every read and every save and also removes the
half-made ``.new-*`` folders a crash leaves. ``tests/training/test_checkpoint_atomic.py`` kills a
saving process between the steps and checks it.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import torch

from heritage_nerf.files import write_atomic

STATE = "state.pt"
META = "meta.json"
CRASH_ENV = "HNERF_TEST_CHECKPOINT_CRASH"
"""Tests only: ``between`` (after state.pt, before meta.json) or ``swap`` (between the two
renames) makes :func:`save` kill its own process there (SIGKILL: no clean-up runs)."""


def _siblings(ckpt_dir: Path, kind: str) -> list[Path]:
    parent = ckpt_dir.parent
    if not parent.is_dir():
        return []
    return sorted(p for p in parent.glob(f".{ckpt_dir.name}.{kind}-*") if p.is_dir())


def _whole(d: Path) -> bool:
    return (d / STATE).is_file() and (d / META).is_file()


def _alive(d: Path) -> bool:
    """Is the process that named ``d`` (``...-PID``) another one, still running (saving now)?"""
    try:
        pid = int(d.name.rsplit("-", 1)[1])
    except (IndexError, ValueError):
        return False
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def recover(ckpt_dir: Path) -> None:
    """Put back the checkpoint a crash between the renames left aside, and remove half-made
    ones; folders of a process still saving are left to it."""
    ckpt_dir = Path(ckpt_dir)
    dead_old = [d for d in _siblings(ckpt_dir, "old") if not _alive(d)]
    whole = [d for d in dead_old if _whole(d)]
    if not ckpt_dir.exists() and whole:
        os.replace(whole[-1], ckpt_dir)
    for d in dead_old + [d for d in _siblings(ckpt_dir, "new") if not _alive(d)]:
        shutil.rmtree(d, ignore_errors=True)


def _readable(ckpt_dir: Path) -> Path:
    """The folder to read: the checkpoint, or (while another process swaps it) the one it set aside."""
    if (ckpt_dir / STATE).is_file():
        return ckpt_dir
    aside = [d for d in _siblings(ckpt_dir, "old") if _whole(d)]
    return aside[-1] if aside else ckpt_dir


def _crash_here(point: str) -> None:
    if os.environ.get(CRASH_ENV) == point:
        import signal

        os.kill(os.getpid(), signal.SIGKILL)


def save(ckpt_dir: Path, state: dict, meta: dict) -> Path:
    """Write ``state`` (tensors) and ``meta`` (JSON-able) into ``ckpt_dir``, replacing what is
    there as one unit (see the module docstring)."""
    ckpt_dir = Path(ckpt_dir)
    recover(ckpt_dir)
    ckpt_dir.parent.mkdir(parents=True, exist_ok=True)
    tag = f"{os.getpid()}"
    new = ckpt_dir.parent / f".{ckpt_dir.name}.new-{tag}"
    old = ckpt_dir.parent / f".{ckpt_dir.name}.old-{tag}"
    shutil.rmtree(new, ignore_errors=True)
    new.mkdir()
    try:
        write_atomic(new / STATE, write=lambda f: torch.save(state, f))
        _crash_here("between")
        write_atomic(new / META, json.dumps(meta, indent=2).encode())
        had = ckpt_dir.exists()
        if had:
            os.replace(ckpt_dir, old)
        _crash_here("swap")
        os.replace(new, ckpt_dir)
    except BaseException:
        shutil.rmtree(new, ignore_errors=True)
        if not ckpt_dir.exists() and old.exists():
            os.replace(old, ckpt_dir)  # a failed save (disk full...) keeps the previous checkpoint
        raise
    shutil.rmtree(old, ignore_errors=True)
    return ckpt_dir


def exists(ckpt_dir: Path) -> bool:
    ckpt_dir = Path(ckpt_dir)
    recover(ckpt_dir)
    return (_readable(ckpt_dir) / STATE).is_file()


def load(ckpt_dir: Path, map_location="cpu") -> tuple[dict, dict]:
    """``(state, meta)`` of a checkpoint directory."""
    ckpt_dir = Path(ckpt_dir)
    recover(ckpt_dir)
    d = _readable(ckpt_dir)
    state = torch.load(d / STATE, map_location=map_location, weights_only=False)
    meta = json.loads((d / META).read_text()) if (d / META).exists() else {}
    return state, meta
