"""Fixtures of the publishing tests: one real small run (the ``tiny`` preset trained for a few
seconds on the bundled lego sample at 50 x 50 px and baked with 5 x 5 texel patches), and a
platform app (FastAPI's test client, no worker) with a project whose artifacts are that run."""

from __future__ import annotations

import shutil

import pytest
from publish_helpers import META, SAMPLE


@pytest.fixture(scope="session")
def small_run(tmp_path_factory) -> dict:
    """``{"run", "asset", "scene"}`` of a real run of a few seconds (training ~8 s, bake ~5 s on a
    free core)."""
    import torch

    from heritage_nerf.bake import bake_run
    from heritage_nerf.training import train

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        root = tmp_path_factory.mktemp("publish")
        train(SAMPLE, root / "run", preset="tiny", steps=150, downscale=2, device="cpu", sink=None,
              overrides={"max_rays": 1024, "hits_per_step": 8192})
        bake_run(root / "run", root / "asset", patch=5, extra_views=16, device="cpu")
    finally:
        torch.set_num_threads(before)
    return {"run": root / "run", "asset": root / "asset", "scene": SAMPLE}


@pytest.fixture()
def platform_app(tmp_path, small_run):
    """``(client, store, pid)``: a platform app whose project has the small run as its scene, run
    and asset artifacts (copied into the data dir, as a pipeline job leaves them)."""
    from fastapi.testclient import TestClient

    from heritage_nerf.server.app import create_app
    from heritage_nerf.server.config import ServerConfig

    data = tmp_path / "data"
    app = create_app(ServerConfig(data_dir=data))
    store = app.state.platform.store
    pid = store.create_project(dict(META))["id"]
    jobdir = data / "jobs" / "j1"
    for name in ("run", "asset"):
        shutil.copytree(small_run[name], jobdir / name)
    shutil.copytree(SAMPLE, jobdir / "scene")
    for name in ("scene", "run", "asset"):
        store.add_artifact(pid, "j1", name, f"jobs/j1/{name}")
    with TestClient(app, base_url="http://localhost") as client:
        yield client, store, pid
