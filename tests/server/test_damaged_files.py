"""Regression (found by the reliability bench's truncated-checkpoint case): resuming from a cut
checkpoint failed the job with torch's "PytorchStreamReader failed reading zip archive". Now the
library says the checkpoint is damaged (a RunError), and the platform trains again from the start
(the job ends done; a warning event says why)."""

from __future__ import annotations

import pytest
from server_helpers import LEGO

from heritage_nerf.training import RunError, train


@pytest.mark.slow  # a real (tiny) training run: ~10 s
def test_resuming_from_a_cut_checkpoint_is_a_clear_run_error(tmp_path):
    run = tmp_path / "run"
    train(LEGO, run, preset="tiny", steps=4, downscale=8)
    state = run / "checkpoint" / "state.pt"
    state.write_bytes(state.read_bytes()[:100])
    with pytest.raises(RunError, match="damaged.*delete its checkpoint folder"):
        train(LEGO, run, resume=True)
