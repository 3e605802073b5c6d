"""Regression (found by the reliability bench's fuzzer): a posed-scene zip whose transforms.json
or poses_bounds.npy has the right name but the wrong shape or types made the upload fail with a
500 (TypeError, ZeroDivisionError, EOFError from the loader). It is a 422 now, nothing stored."""

from __future__ import annotations

import io
import json
import sqlite3
import zipfile

import numpy as np
import pytest
from fastapi.testclient import TestClient
from server_helpers import LEGO

from heritage_nerf.data import SceneError, load_scene
from heritage_nerf.server.app import create_app
from heritage_nerf.server.config import Quotas, ServerConfig

GOOD = json.loads((LEGO / "transforms_train.json").read_text())
FRAMES = GOOD["frames"][:2]


def _npy(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(a, np.float32))
    return buf.getvalue()


BAD = {
    "angle is a list": ("transforms.json", json.dumps({**GOOD, "frames": FRAMES, "camera_angle_x": [1]})),
    "angle is zero": ("transforms.json", json.dumps({**GOOD, "frames": FRAMES, "camera_angle_x": 0})),
    "file_path is a list": ("transforms.json", json.dumps({**GOOD, "frames": [{**FRAMES[0], "file_path": [1]}]})),
    "file_path is null": ("transforms.json", json.dumps({**GOOD, "frames": [{**FRAMES[0], "file_path": None}]})),
    "frames is a number": ("transforms.json", json.dumps({**GOOD, "frames": 3})),
    "empty npy": ("poses_bounds.npy", b""),
    "npy of the wrong shape": ("poses_bounds.npy", _npy([1.0, 2.0, 3.0])),
}


def _zip(name: str, data) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for fr in FRAMES:
            z.write(LEGO / (fr["file_path"][2:] + ".png"), "s/" + fr["file_path"][2:] + ".png")
        z.writestr(f"s/{name}", data)
    return buf.getvalue()


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    d = tmp_path_factory.mktemp("scenes") / "data"
    with TestClient(create_app(ServerConfig(data_dir=d, quotas=Quotas(min_free_bytes=0))),
                    raise_server_exceptions=False, base_url="http://localhost") as c:
        yield c, d


@pytest.mark.parametrize("case", list(BAD))
def test_a_scene_file_of_the_wrong_shape_is_refused_with_422(client, case, tmp_path):
    c, d = client
    name, data = BAD[case]
    (tmp_path / name).write_bytes(data if isinstance(data, bytes) else data.encode())
    for fr in FRAMES:
        (tmp_path / "train").mkdir(exist_ok=True)
        (tmp_path / "train" / (fr["file_path"][8:] + ".png")).write_bytes((LEGO / (fr["file_path"][2:] + ".png"))
                                                                          .read_bytes())
    with pytest.raises(SceneError):
        load_scene(tmp_path, "train", 1)
    pid = c.post("/api/projects", json={"title": case}).json()["id"]
    r = c.post(f"/api/projects/{pid}/uploads", files=[("files", ("scene.zip", _zip(name, data), "application/zip"))])
    assert r.status_code == 422 and "does not load" in r.json()["detail"], r.text
    with sqlite3.connect(d / "heritage.db") as db:
        assert db.execute("SELECT COUNT(*) FROM uploads WHERE project_id = ?", (pid,)).fetchone()[0] == 0


def test_a_scene_with_the_sparse_depth_hnerf_process_writes_is_kept_whole(client):
    """A posed scene as ``hnerf process`` writes it: each frame's ``sparse_depth_path`` .npz rides
    along (the upload dropped .npz files, and the scene then failed to load)."""
    c, d = client
    frames = [{**fr, "sparse_depth_path": f"sparse_depth/{i}.npz"} for i, fr in enumerate(FRAMES)]
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for i, fr in enumerate(FRAMES):
            z.write(LEGO / (fr["file_path"][2:] + ".png"), "s/" + fr["file_path"][2:] + ".png")
            npz = io.BytesIO()
            np.savez(npz, uv=np.array([[10.0, 20.0]], np.float32), depth=np.array([3.5], np.float32))
            z.writestr(f"s/sparse_depth/{i}.npz", npz.getvalue())
        z.writestr("s/transforms.json", json.dumps({**GOOD, "frames": frames}))
    pid = c.post("/api/projects", json={"title": "sparse depth"}).json()["id"]
    r = c.post(f"/api/projects/{pid}/uploads", files=[("files", ("scene.zip", buf.getvalue(), "application/zip"))])
    assert r.status_code == 200 and [f["kind"] for f in r.json()["files"]] == ["scene"], r.text
    kept = list((d / "projects" / pid / "uploads").rglob("*.npz"))
    assert len(kept) == 2
    scene = load_scene(kept[0].parents[1], "train", 1)
    assert scene.depths is not None and float(scene.depths.max()) > 0  # the sparse samples were read
