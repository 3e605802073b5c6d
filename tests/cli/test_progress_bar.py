"""The terminal progress bar (cli/progress.py) prints the held-out PSNR of each stage's end."""

from __future__ import annotations

import io

from heritage_nerf.cli.progress import ProgressBar
from heritage_nerf.training import events as ev


def test_held_out_checks_are_printed_with_both_models(capsys):
    out = io.StringIO()
    bar = ProgressBar(out)
    bar(ev.Started(total_steps=100, budget_seconds=60.0, num_images=4, resolution=32))
    bar(ev.HeldOut(step=40, stage=1, elapsed=12.0, continuous=21.234, binary=20.5, views=3, seconds=4.2))
    bar(ev.HeldOut(step=100, stage=3, elapsed=60.0, continuous=None, binary=22.0, views=3, seconds=2.0))
    bar(ev.Finished(step=100, elapsed=60.0, interrupted=False))
    text = capsys.readouterr().out  # tqdm.write: the lines go to stdout, the bar to its file
    assert "held out after stage 1 (step 40, 3 views): continuous 21.23 dB, binary 20.50 dB (4 s" in text
    assert "held out after stage 3 (step 100, 3 views): binary 22.00 dB (2 s" in text
