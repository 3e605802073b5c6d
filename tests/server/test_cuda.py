"""A ``--device cuda`` worker takes the training job that asked for CUDA and trains on the GPU."""

from __future__ import annotations

import json

import pytest
from server_helpers import Server, lego_scene_project, wait_job


@pytest.mark.cuda
def test_cuda_worker_takes_the_cuda_training_job(tmp_path, lego_zip):
    torch = pytest.importorskip("torch")
    if not torch.cuda.is_available():
        pytest.skip("no CUDA device on this machine")
    srv = Server(tmp_path / "data", extra=["--device", "cuda"]).start()
    try:
        with srv.client() as c:
            pid = lego_scene_project(c, lego_zip)
            job = c.post(f"/api/projects/{pid}/jobs", json={"kind": "train", "preset": "tiny", "steps": 100,
                                                            "device": "cuda"}).json()
            assert wait_job(c, job["id"], timeout=300)["state"] == "done"
        events = [json.loads(x) for x in (srv.data_dir / "jobs" / job["id"] / "events.jsonl").read_text().splitlines()]
        assert [e["device"] for e in events if e["type"] == "started"][0].startswith("cuda")
    finally:
        srv.stop()
