"""Metric scale: values by hand, storage in scenes and assets, the CLI, and refusals."""

import json
import math

import numpy as np
import pytest

from heritage_nerf.cli.main import main
from heritage_nerf.measure.scale import (
    UNSCALED,
    Scale,
    ScaleError,
    format_length,
    read_scale,
    scale_from_cameras,
    scale_from_lengths,
    scale_from_points,
    sensor_scale,
    write_scale,
)


def _transforms(**extra):
    def frame(name, x, y, z):
        return {"file_path": name, "transform_matrix": [[1, 0, 0, x], [0, 1, 0, y], [0, 0, 1, z], [0, 0, 0, 1]]}
    return {"frames": [frame("images/a.jpg", 0, 0, 0), frame("images/b.jpg", 3, 4, 0),
                       frame("images/c.jpg", 0, 0, 1)], **extra}


def test_points_give_metres_per_unit():
    s = scale_from_points([0, 0, 0], [3, 4, 0], 10.0)  # 5 units apart
    assert s.metres_per_unit == pytest.approx(2.0) and s.method == "length" and s.residual == 0.0
    assert s.metres(1.5) == pytest.approx(3.0)


def test_least_squares_and_residual():
    # 1 unit -> 1.0 m, 2 units -> 2.2 m: s minimises (s-1)^2 + (2s-2.2)^2 -> s = 5.4/5 = 1.08
    s = scale_from_lengths([([0, 0, 0], [1, 0, 0], 1.0), ([0, 0, 0], [0, 2, 0], 2.2)])
    assert s.metres_per_unit == pytest.approx(1.08)
    rel = [(1.08 - 1.0) / 1.0, (2.16 - 2.2) / 2.2]
    assert s.residual == pytest.approx(math.sqrt((rel[0] ** 2 + rel[1] ** 2) / 2))


def test_cameras_by_file_name():
    s = scale_from_cameras(_transforms(), "a.jpg", "images/b.jpg", 5.0)
    assert s.metres_per_unit == pytest.approx(1.0)
    assert "a.jpg" in s.note and "b.jpg" in s.note


@pytest.mark.parametrize("args, words", [
    (([0, 0, 0], [1, 0, 0], 0.0), "positive"),
    (([0, 0, 0], [1, 0, 0], -2), "positive"),
    (([0, 0, 0], [1, 0, 0], float("nan")), "positive"),
    (([0, 0, 0], [1, 0, 0], "abc"), "number"),
    (([1, 2, 3], [1, 2, 3], 1.0), "same point"),
    (([1, 2], [1, 2, 3], 1.0), "three"),
])
def test_bad_lengths_are_refused(args, words):
    with pytest.raises(ScaleError, match=words):
        scale_from_points(*args)


def test_bad_cameras_are_refused():
    with pytest.raises(ScaleError, match="no registered photo named z.jpg"):
        scale_from_cameras(_transforms(), "a.jpg", "z.jpg", 1.0)
    with pytest.raises(ScaleError, match="same photo"):
        scale_from_cameras(_transforms(), "a.jpg", "images/a.jpg", 1.0)


def test_sensor_scale_from_rgbd_normalisation():
    t = _transforms(normalization={"scale": 0.5, "source_units": "metres"})
    s = sensor_scale(t)
    assert s.method == "sensor" and s.metres_per_unit == pytest.approx(2.0)
    assert sensor_scale(_transforms(normalization={"scale": 0.5, "source_units": "colmap"})) is None


def test_scale_round_trip_in_scene_and_asset(tmp_path):
    scene = tmp_path / "scene"
    scene.mkdir()
    (scene / "transforms.json").write_text(json.dumps(_transforms()))
    assert read_scale(scene) == UNSCALED
    write_scale(scene, scale_from_points([0, 0, 0], [0, 0, 2], 1.0))
    stored = json.loads((scene / "transforms.json").read_text())
    assert stored["scale"]["metres_per_unit"] == pytest.approx(0.5) and stored["scale"]["method"] == "length"
    assert len(stored["frames"]) == 3  # nothing else changed
    asset = tmp_path / "asset"
    asset.mkdir()
    (asset / "manifest.json").write_text(json.dumps({"format": "heritage-nerf-asset"}))
    write_scale(asset, Scale(0.25, "length", 0.01, "x"))
    assert read_scale(asset) == Scale(0.25, "length", 0.01, "x")
    with pytest.raises(ScaleError, match="neither"):
        write_scale(tmp_path, UNSCALED)


def test_scale_object_rules():
    with pytest.raises(ScaleError, match="unknown scale method"):
        Scale(1.0, "guess")
    with pytest.raises(ScaleError, match="positive"):
        Scale(0.0, "length")
    assert format_length(2.0, UNSCALED) == "2 units (unscaled)"
    assert format_length(0.5, Scale(2.0, "length", 0.005)) == "1.000 m ± 0.5 %"
    assert format_length(0.002, Scale(2.0, "length")) == "4.0 mm"


def test_cli_sets_and_shows(tmp_path, capsys):
    scene = tmp_path / "scene"
    scene.mkdir()
    (scene / "transforms.json").write_text(json.dumps(_transforms()))
    assert main(["scale", str(scene), "--cameras", "a.jpg", "b.jpg", "--distance", "2.5"]) == 0
    assert read_scale(scene).metres_per_unit == pytest.approx(0.5)
    assert main(["scale", str(scene), "--points", "0", "0", "0", "0", "0", "4", "--distance", "2"]) == 0
    assert read_scale(scene).metres_per_unit == pytest.approx(0.5)
    capsys.readouterr()
    assert main(["scale", str(scene), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["method"] == "length"
    before = (scene / "transforms.json").read_text()
    assert main(["scale", str(scene), "--points", "1", "1", "1", "1", "1", "1", "--distance", "2"]) == 2
    assert main(["scale", str(scene), "--cameras", "a.jpg", "b.jpg", "--distance", "0"]) == 2
    assert main(["scale", str(scene), "--cameras", "a.jpg", "b.jpg"]) == 2
    err = capsys.readouterr().err
    assert "same point" in err and "positive" in err and "--distance" in err
    assert (scene / "transforms.json").read_text() == before  # nothing stored on refusal


def test_gps_scale_by_hand():
    from heritage_nerf.measure.scale import EARTH_RADIUS_M, scale_from_gps

    # four cameras 10 m apart eastward per step (GPS), 2 units apart in the scene: 5 m per unit
    dlon = math.degrees(10.0 / (EARTH_RADIUS_M * math.cos(math.radians(48.0))))
    centres = {f"c{i}": np.array([2.0 * i, 0.0, 0.3 * i]) for i in range(4)}  # z (up) ignored without altitude
    gps = {f"c{i}": (48.0, 2.0 + i * dlon, None) for i in range(4)}
    s = scale_from_gps(centres, gps)
    assert s.method == "exif" and s.metres_per_unit == pytest.approx(5.0, rel=1e-3)
    assert s.residual == pytest.approx(0.0, abs=1e-3)
    assert scale_from_gps(centres, {"c0": gps["c0"], "c1": gps["c1"]}) is None  # too few photos
    near = {k: (48.0, 2.0 + i * dlon * 0.01, None) for i, k in enumerate(gps)}  # 10 cm apart: no baseline
    assert scale_from_gps(centres, near) is None


def test_exif_gps_is_read_from_a_jpeg(tmp_path):
    from PIL import Image

    from heritage_nerf.capture.images import exif_gps

    im = Image.new("RGB", (8, 8))
    exif = im.getexif()
    gps = exif.get_ifd(0x8825)
    gps.update({1: "S", 2: (33.0, 51.0, 36.0), 3: "W", 4: (70.0, 30.0, 0.0), 5: 0, 6: 120.5})
    im.save(tmp_path / "a.jpg", exif=exif)
    lat, lon, alt = exif_gps(tmp_path / "a.jpg")
    assert lat == pytest.approx(-(33 + 51 / 60 + 36 / 3600)) and lon == pytest.approx(-70.5)
    assert alt == pytest.approx(120.5)
    Image.new("RGB", (8, 8)).save(tmp_path / "b.jpg")
    assert exif_gps(tmp_path / "b.jpg") is None
