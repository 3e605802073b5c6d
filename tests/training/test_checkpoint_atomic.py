"""training/checkpoint: state.pt and meta.json are one unit. A process killed (SIGKILL) while
saving -- between the two files, or between the two renames -- leaves the previous checkpoint
whole, and the next read puts it back and clears what the crash left."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import torch

from heritage_nerf.training import checkpoint

SAVE_B = """
import sys, torch
from heritage_nerf.training import checkpoint
checkpoint.save(sys.argv[1], {"w": torch.full((3,), 2.0), "step": 2}, {"step": 2})
"""


def _save_b_and_die(ckpt, where: str) -> int:
    env = {**os.environ, checkpoint.CRASH_ENV: where}
    return subprocess.run([sys.executable, "-c", SAVE_B, str(ckpt)], env=env, timeout=120).returncode


def _a(ckpt):
    checkpoint.save(ckpt, {"w": torch.full((3,), 1.0), "step": 1}, {"step": 1})


def _leftovers(ckpt):
    return sorted(p.name for p in ckpt.parent.iterdir() if p.name != ckpt.name)


def test_a_save_replaces_both_files_and_leaves_nothing_beside(tmp_path):
    ckpt = tmp_path / "run" / "checkpoint"
    _a(ckpt)
    checkpoint.save(ckpt, {"w": torch.full((3,), 2.0), "step": 2}, {"step": 2})
    state, meta = checkpoint.load(ckpt)
    assert state["step"] == 2 == meta["step"] and float(state["w"][0]) == 2.0
    assert _leftovers(ckpt) == [] and sorted(p.name for p in ckpt.iterdir()) == ["meta.json", "state.pt"]


@pytest.mark.parametrize("where", ["between", "swap"])
def test_kill_9_while_saving_leaves_the_previous_checkpoint_whole(tmp_path, where):
    ckpt = tmp_path / "run" / "checkpoint"
    _a(ckpt)
    rc = _save_b_and_die(ckpt, where)
    assert rc == -9, "the saving process should have been killed where asked"
    if where == "swap":  # killed between the renames: the live folder is aside
        assert not ckpt.exists() and _leftovers(ckpt)
    assert checkpoint.exists(ckpt)
    state, meta = checkpoint.load(ckpt)
    assert state["step"] == 1 == meta["step"] and float(state["w"][0]) == 1.0
    assert _leftovers(ckpt) == []  # what the crash left is gone
    checkpoint.save(ckpt, {"w": torch.zeros(3), "step": 3}, {"step": 3})  # and saving goes on
    assert checkpoint.load(ckpt)[1]["step"] == 3 and _leftovers(ckpt) == []


def test_a_failed_save_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    ckpt = tmp_path / "run" / "checkpoint"
    _a(ckpt)

    def full_disk(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", full_disk)
    with pytest.raises(OSError):
        checkpoint.save(ckpt, {"step": 2}, {"step": 2})
    monkeypatch.undo()
    assert checkpoint.load(ckpt)[1]["step"] == 1 and _leftovers(ckpt) == []


def test_a_reader_during_another_process_swap_reads_the_folder_set_aside(tmp_path):
    ckpt = tmp_path / "run" / "checkpoint"
    _a(ckpt)
    # as another process (pid 1 is alive and is not this one) leaves it between its renames
    os.replace(ckpt, ckpt.parent / ".checkpoint.old-1")
    assert checkpoint.exists(ckpt) and checkpoint.load(ckpt)[1]["step"] == 1
    assert not ckpt.exists(), "a live saver's folders are left to it"
