"""render/camera_path: the camera-path JSON (docs/camera-path.md) and its interpolation, by hand."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from heritage_nerf.render import camera_path as cp

DOCS = Path(__file__).resolve().parents[2] / "docs" / "camera-path.md"
ID = [0.0, 0.0, 0.0, 1.0]


def _path(positions, times=None, quats=None, fovs=None, duration=None, fps=10.0) -> cp.CameraPath:
    n = len(positions)
    times = list(range(n)) if times is None else times
    quats = [ID] * n if quats is None else quats
    fovs = [40.0] * n if fovs is None else fovs
    d = {"format": cp.FORMAT, "version": 1, "fps": fps, "duration": duration or float(max(times[-1], 1)),
         "keyframes": [{"time": float(t), "position": list(map(float, p)), "quaternion": list(q), "fovY": f}
                       for t, p, q, f in zip(times, positions, quats, fovs)]}
    return cp.parse_camera_path(d)


def test_one_keyframe_is_constant():
    p = _path([[1, 2, 3]], times=[0.0], duration=2.0)
    for t in (-1.0, 0.0, 0.7, 2.0, 5.0):
        pos, q, fov = p.sample(t)
        assert pos.tolist() == [1, 2, 3] and q.tolist() == ID and fov == 40.0


def test_two_keyframes_are_linear_in_position_and_fov():
    p = _path([[0, 0, 0], [2, 4, -2]], times=[0.0, 2.0], fovs=[30.0, 50.0])
    pos, _, fov = p.sample(0.5)
    np.testing.assert_allclose(pos, [0.5, 1.0, -0.5], atol=1e-12)
    assert fov == pytest.approx(35.0)


def test_catmull_rom_by_hand():
    # tangents at keyframes 1 and 2: (p2 - p0) / 2 = (0.5, 0.5, 0) and (p3 - p1) / 2 = (-0.5, 0.5, 0);
    # at u = 1/2: h00 = h01 = 1/2, h10 = 1/8, h11 = -1/8
    p = _path([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    np.testing.assert_allclose(p.sample(1.5)[0], [1.125, 0.5, 0.0], atol=1e-12)
    for i, want in enumerate([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]):
        np.testing.assert_allclose(p.sample(float(i))[0], want, atol=1e-12)


def test_evenly_spaced_points_on_a_line_stay_on_it_at_constant_speed():
    p = _path([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]])
    for t in np.linspace(0, 3, 31):
        np.testing.assert_allclose(p.sample(float(t))[0], [t, 0, 0], atol=1e-12)


def test_uneven_times_keep_the_velocity_continuous():
    p = _path([[0, 0, 0], [1, 0, 0], [3, 2, 0]], times=[0.0, 0.5, 2.0])
    eps = 1e-6
    v_left = (p.sample(0.5)[0] - p.sample(0.5 - eps)[0]) / eps
    v_right = (p.sample(0.5 + eps)[0] - p.sample(0.5)[0]) / eps
    np.testing.assert_allclose(v_left, v_right, atol=1e-4)
    np.testing.assert_allclose(v_left, [3 / 2, 2 / 2, 0], atol=1e-4)  # (p2 - p0) / (t2 - t0)


def test_slerp_halfway_and_shortest_arc():
    qz90 = [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]
    want = [0.0, 0.0, math.sin(math.pi / 8), math.cos(math.pi / 8)]
    np.testing.assert_allclose(cp.slerp(np.array(ID), np.array(qz90), 0.5), want, atol=1e-12)
    # -q is the same rotation: the shortest arc still goes 45 degrees, not 135
    got = cp.slerp(np.array(ID), -np.array(qz90), 0.5)
    np.testing.assert_allclose(cp.quat_to_matrix(got), cp.quat_to_matrix(want), atol=1e-12)
    p = _path([[0, 0, 0], [0, 0, 0]], quats=[ID, qz90])
    np.testing.assert_allclose(p.sample(0.25)[1], [0, 0, math.sin(math.pi / 16), math.cos(math.pi / 16)], atol=1e-12)


def test_frame_times_hit_both_ends():
    p = _path([[0, 0, 0], [1, 0, 0]], times=[0.0, 2.0], fps=3.0)
    assert p.num_frames == 6
    np.testing.assert_allclose(p.frame_times(), [0, 0.4, 0.8, 1.2, 1.6, 2.0])
    assert _path([[0, 0, 0]], times=[0.0], duration=0.01, fps=10.0).frame_times().tolist() == [0.0]


def test_quaternion_matrix_round_trip_on_every_branch():
    rng = np.random.default_rng(0)
    qs = [rng.normal(size=4) for _ in range(50)]
    qs += [np.array(v, float) for v in ([1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [1, 1, 0, 0])]
    for q in qs:
        q = q / np.linalg.norm(q)
        m = cp.quat_to_matrix(q)
        np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(m) == pytest.approx(1.0)
        back = cp.matrix_to_quat(m)
        np.testing.assert_allclose(cp.quat_to_matrix(back), m, atol=1e-12)
        assert back[3] >= 0


def test_cameras_have_the_fov_size_and_pose():
    qz90 = [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]
    p = _path([[1, 2, 3], [1, 2, 3]], quats=[qz90, qz90], fovs=[90.0, 90.0], times=[0.0, 1.0], fps=4.0)
    cams = p.cameras(200, 100)
    assert len(cams) == 4
    c = cams[0]
    assert (c.width, c.height) == (200, 100)
    np.testing.assert_allclose(c.intrinsics.numpy(), [50, 50, 100, 50], atol=1e-4)
    np.testing.assert_allclose(c.c2w[:3, 3].numpy(), [1, 2, 3], atol=1e-6)
    np.testing.assert_allclose(c.c2w[:3, 0].numpy(), [0, 1, 0], atol=1e-6)  # camera x = world y
    with pytest.raises(cp.CameraPathError, match="width/height"):
        p.cameras()


def test_look_at_and_keyframe_from_c2w():
    m = cp.look_at([0, -4, 0], [0, 0, 0], [0, 0, 1])
    np.testing.assert_allclose(m[:3, 2], [0, -1, 0], atol=1e-12)  # camera looks along -z = +y world
    np.testing.assert_allclose(m[:3, 1], [0, 0, 1], atol=1e-12)
    k = cp.keyframe_from_c2w(0.0, m, 40.0)
    np.testing.assert_allclose(cp.quat_to_matrix(k.quaternion), m[:3, :3], atol=1e-12)
    orbit = cp.orbit_path([0, 0, 0], 4.0, 1.0, keyframes=5, seconds=2.0)
    assert len(orbit.keyframes) == 5 and orbit.keyframes[-1].time == 2.0
    np.testing.assert_allclose(orbit.keyframes[0].position, orbit.keyframes[-1].position, atol=1e-12)


def test_save_load_round_trip(tmp_path):
    p = _path([[0, 0, 0], [1, 2, 3], [4, 5, 6]], fps=24.0)
    p.width, p.height = 64, 48
    f = p.save(tmp_path / "path.json")
    q = cp.load_camera_path(f)
    assert q.to_json() == p.to_json()
    assert json.loads(f.read_text())["format"] == "heritage-nerf-camera-path"


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.update(format="nope"), "format"),
    (lambda d: d.update(version=2), "version 2"),
    (lambda d: d.update(fps=0), "fps"),
    (lambda d: d.update(duration=-1), "duration"),
    (lambda d: d.update(interpolation="linear"), "interpolation"),
    (lambda d: d.update(width=10.5), "width"),
    (lambda d: d.update(keyframes=[]), "non-empty"),
    (lambda d: d["keyframes"][1].update(time=0.0), "increase"),
    (lambda d: d["keyframes"][1].update(time=99.0), r"keyframes\[1\].time"),
    (lambda d: d["keyframes"][0].update(quaternion=[0, 0, 0, 0]), "zero"),
    (lambda d: d["keyframes"][0].update(position=[0, 0]), r"keyframes\[0\].position"),
    (lambda d: d["keyframes"][0].update(fovY=180), "fovY"),
    (lambda d: d["keyframes"][0].pop("fovY"), "fovY"),
])
def test_bad_paths_say_what_is_wrong(edit, match):
    d = _path([[0, 0, 0], [1, 0, 0]]).to_json()
    edit(d)
    with pytest.raises(cp.CameraPathError, match=match):
        cp.parse_camera_path(d)


def test_bad_files(tmp_path):
    with pytest.raises(cp.CameraPathError, match="no such file"):
        cp.load_camera_path(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(cp.CameraPathError, match="not valid JSON"):
        cp.load_camera_path(tmp_path / "bad.json")


def test_the_documented_example_is_valid():
    blocks = re.findall(r"```json\n(.*?)```", DOCS.read_text(), re.S)
    assert blocks, "docs/camera-path.md has no json example"
    p = cp.parse_camera_path(json.loads(blocks[0]))
    assert p.num_frames == round(p.duration * p.fps) and len(p.keyframes) >= 2
