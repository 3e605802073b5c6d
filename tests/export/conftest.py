"""Fixtures of the export tests: one small baked asset per session (the ``tiny`` preset trained
for a few seconds on the bundled lego sample at 50 x 50 px, baked with 5 x 5 texel patches so the
files stay small), plus sample metadata and annotations."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "samples" / "lego_100"


@pytest.fixture(scope="session")
def export_asset(tmp_path_factory) -> Path:
    import torch

    from heritage_nerf.bake import bake_run
    from heritage_nerf.training import train

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        root = tmp_path_factory.mktemp("export")
        train(SAMPLE, root / "run", preset="tiny", steps=150, downscale=2, device="cpu", sink=None,
              overrides={"max_rays": 1024, "hits_per_step": 8192})
        bake_run(root / "run", root / "asset", patch=5, extra_views=16, device="cpu")
    finally:
        torch.set_num_threads(before)
    return root / "asset"


@pytest.fixture(scope="session")
def metadata() -> dict:
    return {"title": "Lego bulldozer <test>", "description": "A toy, baked for the export tests.",
            "creator": "heritage-nerf tests", "licence": "CC-BY-4.0", "year": 2026,
            "keywords": ["toy", "synthetic"]}


@pytest.fixture(scope="session")
def annotations() -> list[dict]:
    return [{"title": "Bucket", "text": "The front bucket & its teeth.", "anchor": [0.0, -0.6, 0.1]},
            {"title": "Cab", "text": "Where the driver sits.", "anchor": [0.0, 0.1, 0.4],
             "camera": {"position": [3.0, -3.0, 2.0], "look_at": [0.0, 0.0, 0.0], "fovY": 40}}]
