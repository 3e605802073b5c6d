"""A forward-facing scene trains: the regression issue 28 found (LLFF scenes 4 dB down).

The distortion loss acting while the coarse model carved put every ray's weight on one layer;
the carve mask then kept only that layer and the fine model could never find the rest: on
fern at 252 x 189 px, 400 steps of ``fast``, 1.3 hits per ray in stage 1 and a training PSNR
of 16.6 dB (weight 0.03), or 15 hits and 18.7 dB (0.01). Trained as shipped it must keep its
depth layers and reach the training PSNR measured when this was fixed (22 hits, 19.4 dB).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

SHARED = Path(os.environ.get("HNERF_SHARED", Path(__file__).resolve().parents[3] / "shared")) / "datasets"
FERN = SHARED / "nerf_llff_data" / "fern"


@pytest.mark.skipif(not FERN.is_dir(), reason=f"needs the shared LLFF fern ({FERN}); CI has it")
def test_fern_keeps_its_layers_and_trains():
    from heritage_nerf.data import load_scene
    from heritage_nerf.training.config import preset
    from heritage_nerf.training.trainer import Trainer

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        cfg = preset("fast")
        cfg.steps, cfg.minutes, cfg.holdout_views = 400, None, 0
        tr = Trainer(load_scene(FERN, "train", 16), cfg, "cpu")
        assert tr.model.space.kind == "ndc"
        stats = []
        while not tr.done():
            stats.append(tr.train_step())
    finally:
        torch.set_num_threads(before)
    stage1 = [s["hits_per_ray"] for s in stats if s["stage"] == 1]
    psnr = sum(s["psnr"] for s in stats[-20:]) / 20
    assert sum(stage1) / len(stage1) >= 15.0
    assert psnr >= 19.0
