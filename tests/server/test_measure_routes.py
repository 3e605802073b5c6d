"""Measurements and the metric scale through the real FastAPI app (in process, TestClient): save,
list, delete, the export zip; the scale from two points or two photos written into the scene and
the asset; and every refusal (nothing stored after one)."""

from __future__ import annotations

import importlib.util
import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]


def _quad_asset(root: Path) -> Path:
    """The viewer tests' one-quad asset (tests/web/conftest.py), loaded by path (conftests are not
    importable by name from another folder)."""
    spec = importlib.util.spec_from_file_location("web_fixtures_21", REPO / "tests" / "web" / "conftest.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return Path(mod.make_quad_asset(root))


def _scene(root: Path, metric: bool = False) -> Path:
    """A scene folder with three cameras 1, 2 and 3 units from the first (transforms.json only)."""
    root.mkdir(parents=True)
    frames = []
    for i, x in enumerate((0.0, 1.0, 3.0)):
        m = np.eye(4)
        m[:3, 3] = [x, 0.0, 2.0]
        frames.append({"file_path": f"images/r_{i}.png", "transform_matrix": m.tolist()})
    t = {"camera_angle_x": 0.8, "frames": frames}
    if metric:
        t["normalization"] = {"scale": 0.5, "source_units": "m"}
    (root / "transforms.json").write_text(json.dumps(t))
    return root


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    """One app for the module (each test makes its own projects): starting one per test would
    cost more than the tests."""
    from fastapi.testclient import TestClient

    from heritage_nerf.server.app import create_app
    from heritage_nerf.server.config import ServerConfig

    data = tmp_path_factory.mktemp("measure") / "data"
    app = create_app(ServerConfig(data_dir=data))
    with TestClient(app, base_url="http://localhost") as c:
        c.store = app.state.platform.store
        c.data = data
        yield c


def _project(c, asset: bool = True, scene: bool = True, metric: bool = False) -> str:
    pid = c.post("/api/projects", json={"title": "Relief"}).json()["id"]
    d = c.data / "projects" / pid
    if scene:
        _scene(d / "scene", metric)
        c.store.add_artifact(pid, "job1", "scene", f"projects/{pid}/scene")
    if asset:
        _quad_asset(d / "asset")
        c.store.add_artifact(pid, "job1", "asset", f"projects/{pid}/asset")
    return pid


def test_measurements_save_list_delete_and_export(client):
    c = client
    pid = _project(c)
    base = f"/api/projects/{pid}/measurements"
    d = c.post(base, json={"kind": "distance", "points": [[0, 0, 0], [0.3, 0.4, 0]], "label": "crack"}).json()
    assert d["value"] == pytest.approx(0.5) and d["text"] == "0.5 units (unscaled)" and d["label"] == "crack"
    p = c.post(base, json={"kind": "polyline", "points": [[0, 0, 0], [1, 0, 0], [1, 2, 0], [1, 2, 2]]}).json()
    assert p["value"] == pytest.approx(5.0)
    h = c.post(base, json={"kind": "height", "points": [[0, 0, 0.1], [0.5, 0.2, 0.8]]}).json()  # up = +z
    assert h["value"] == pytest.approx(0.7) and h["plane"]["normal"] == [0, 0, 1]
    h3 = c.post(base, json={"kind": "height", "points": [[0, 0, 1], [1, 0, 1], [0, 1, 1], [3, 3, 0.25]]}).json()
    assert h3["value"] == pytest.approx(-0.75)  # the plane z = 1, its normal turned up: the point is below
    a = c.post(base, json={"kind": "angle", "points": [[1, 0, 0], [0, 0, 0], [1, 1, 0]]}).json()
    assert a["value"] == pytest.approx(45.0) and a["unit"] == "degrees"
    assert [m["kind"] for m in c.get(base).json()] == ["distance", "polyline", "height", "height", "angle"]
    assert c.delete(f"{base}/{p['id']}").status_code == 200
    assert c.delete(f"{base}/{p['id']}").status_code == 404
    assert len(c.get(base).json()) == 4
    z = zipfile.ZipFile(io.BytesIO(c.get(f"/api/projects/{pid}/export").content))
    exported = json.loads(z.read("measurements.json"))
    assert [m["kind"] for m in exported] == ["distance", "height", "height", "angle"]
    assert exported[0]["points"] == [[0, 0, 0], [0.3, 0.4, 0]] and exported[0]["label"] == "crack"
    # after a scale is set the readouts are metric (the stored values stay in scene units)
    r = c.post(f"/api/projects/{pid}/scale", json={"points": [[0, 0, 0], [0, 0, 2]], "distance_m": 1.0})
    assert r.status_code == 200
    m = c.get(base).json()[0]
    assert m["value"] == pytest.approx(0.5) and m["text"] == "25.00 cm"


@pytest.mark.parametrize("body, words", [
    ({"kind": "distance", "points": [[0, 0, 0]]}, "needs exactly 2 points, got 1"),
    ({"kind": "distance", "points": [[0, 0, 0], [1, 2, 3], [1, 1, 1]]}, "got 3"),
    ({"kind": "distance", "points": [[0, 0, 0], None]}, "empty sky"),
    ({"kind": "distance", "points": [[0, 0, 0], [1, 2]]}, "point 2 must be three finite numbers"),
    ({"kind": "distance", "points": [[0, 0, 0], [1, 2, "x"]]}, "point 2"),
    ({"kind": "distance", "points": [[0, 0, 0], [0, 0, 0]]}, "same point"),
    ({"kind": "angle", "points": [[1, 0, 0], [0, 0, 0]]}, "exactly 3"),
    ({"kind": "height", "points": [[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 0, 1]]}, "one line"),
    ({"kind": "volume", "points": [[0, 0, 0], [1, 0, 0]]}, "kind"),
])
def test_bad_measurements_are_refused_and_nothing_is_stored(client, body, words):
    pid = _project(client, asset=False, scene=False)
    r = client.post(f"/api/projects/{pid}/measurements", json=body)
    assert r.status_code == 422 and words in r.json()["detail"], r.json()
    assert client.get(f"/api/projects/{pid}/measurements").json() == []


def test_non_finite_point_is_refused(client):
    pid = _project(client, asset=False, scene=False)
    raw = '{"kind": "distance", "points": [[0, 0, 0], [NaN, 0, 1]]}'  # Python's json reads NaN
    r = client.post(f"/api/projects/{pid}/measurements", content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 422 and "finite" in r.json()["detail"]
    assert client.get(f"/api/projects/{pid}/measurements").json() == []


def test_scale_from_points_and_cameras_written_to_scene_and_asset_then_removed(client):
    from heritage_nerf.measure.scale import read_scale

    c = client
    pid = _project(c)
    url = f"/api/projects/{pid}/scale"
    assert c.get(url).json()["method"] == "none"
    s = c.post(url, json={"points": [[0, 0, 0], [0.1, 0, 0]], "distance_m": 0.05}).json()
    assert s["method"] == "length" and s["metres_per_unit"] == pytest.approx(0.5)
    d = c.data / "projects" / pid
    for where in (d / "asset", d / "scene"):  # both files carry it; the model files are untouched
        assert read_scale(where).metres_per_unit == pytest.approx(0.5)
    assert c.get(url).json()["metres_per_unit"] == pytest.approx(0.5)
    # re-set from the two photos 3 units apart, 1.5 m on site
    s = c.post(url, json={"cameras": ["r_0.png", "r_2.png"], "distance_m": 1.5}).json()
    assert s["metres_per_unit"] == pytest.approx(0.5) and "r_0" in s["note"]
    s = c.post(url, json={"cameras": ["r_0.png", "r_1.png"], "distance_m": 2.0}).json()
    assert read_scale(d / "asset").metres_per_unit == pytest.approx(2.0) == read_scale(d / "scene").metres_per_unit
    assert c.delete(url).json()["method"] == "none"
    assert read_scale(d / "asset").metres_per_unit is None and read_scale(d / "scene").metres_per_unit is None


def test_removing_the_scale_of_an_rgbd_capture_goes_back_to_the_sensor(client):
    pid = _project(client, metric=True)
    url = f"/api/projects/{pid}/scale"
    client.post(url, json={"points": [[0, 0, 0], [1, 0, 0]], "distance_m": 3.0})
    s = client.delete(url).json()
    assert s["method"] == "sensor" and s["metres_per_unit"] == pytest.approx(2.0)
    # the sensor's own scale is not offered for removal: it would come straight back
    d = client.data / "projects" / pid
    before = (d / "asset" / "manifest.json").read_bytes()
    r = client.delete(url)
    assert r.status_code == 409 and "depth sensor" in r.json()["detail"]
    assert (d / "asset" / "manifest.json").read_bytes() == before


@pytest.mark.parametrize("body, status, words", [
    ({"points": [[0, 0, 0], [1, 0, 0]], "distance_m": 0}, 422, "positive number of metres"),
    ({"points": [[0, 0, 0], [1, 0, 0]], "distance_m": -2}, 422, "positive"),
    ({"points": [[0.2, 0, 0], [0.2, 0, 0]], "distance_m": 1}, 422, "same point"),
    ({"points": [[0, 0, 0]], "distance_m": 1}, 422, "exactly two points"),
    ({"points": [[0, 0, 0], [1, 0, None]], "distance_m": 1}, 422, "point 2"),
    ({"cameras": ["r_0.png", "nope.jpg"], "distance_m": 1}, 422, "no registered photo named nope.jpg"),
    ({"cameras": ["r_1.png", "r_1.png"], "distance_m": 1}, 422, "same photo"),
    ({"distance_m": 1}, 422, "either"),
    ({"points": [[0, 0, 0], [1, 0, 0]], "cameras": ["r_0.png", "r_1.png"], "distance_m": 1}, 422, "either"),
])
def test_bad_scales_are_refused_and_nothing_is_written(client, body, status, words):
    pid = _project(client)
    d = client.data / "projects" / pid
    before = [(d / "asset" / "manifest.json").read_bytes(), (d / "scene" / "transforms.json").read_bytes()]
    r = client.post(f"/api/projects/{pid}/scale", json=body)
    assert r.status_code == status and words in r.json()["detail"], r.json()
    assert [(d / "asset" / "manifest.json").read_bytes(), (d / "scene" / "transforms.json").read_bytes()] == before


def test_scale_without_an_asset_is_refused(client):
    pid = _project(client, asset=False)
    before = (client.data / "projects" / pid / "scene" / "transforms.json").read_bytes()
    r = client.post(f"/api/projects/{pid}/scale", json={"points": [[0, 0, 0], [1, 0, 0]], "distance_m": 1})
    assert r.status_code == 409 and "no baked asset" in r.json()["detail"]
    assert client.delete(f"/api/projects/{pid}/scale").status_code == 409
    assert (client.data / "projects" / pid / "scene" / "transforms.json").read_bytes() == before
    assert client.get("/api/projects/nope/scale").status_code == 404
