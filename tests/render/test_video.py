"""render/video + cli/video: a camera path of a hand-made asset as an H.264 MP4, decoded back with
PyAV (frame count, size, content), and the errors of the CLI helper."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from heritage_nerf.bake import atlas
from heritage_nerf.bake import manifest as mf
from heritage_nerf.bake.bundle import write_asset
from heritage_nerf.bake.mesh import mesh_bytes
from heritage_nerf.bake.textures import rgba_png
from heritage_nerf.cli.errors import UsageError
from heritage_nerf.render import camera_path as cp
from heritage_nerf.render import load_asset, render_asset
from heritage_nerf.render.video import VideoError, render_path_video, video_size

av = pytest.importorskip("av")
P = 5


@pytest.fixture(scope="module")
def quad_asset(tmp_path_factory):
    """One quad over [-1, 1]^2 in z = 0; red = feature 0 (a ramp along s), green = feature 4."""
    pg = atlas.plan_pages(1, P, 64)[0]
    corners = np.array([[[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]])
    f0 = np.zeros((P, P, 4), np.uint8)
    f1 = np.zeros((P, P, 4), np.uint8)
    for row in range(P):
        for k in range(P):
            f0[row, k, 0] = 20 + 50 * k
            f1[row, k, 0] = 30 + 40 * row
    w = np.zeros((11, 3))
    w[0, 0], w[4, 1] = 6.0, 6.0
    mlp = {"0_weights": w.tolist(), "0_bias": [-3.0, -3.0, 0.0], "obj_num": 1}
    mesh, n_vertices = mesh_bytes(corners)
    pages = [{**mf.page_files(0), "quads": 1, "vertices": n_vertices, "width": pg.width, "height": pg.height}]
    files = {"shape0.mesh.bin": mesh,
             "shape0.pngfeat0.png": rgba_png(atlas.page_image(pg, f0[None])),
             "shape0.pngfeat1.png": rgba_png(atlas.page_image(pg, f1[None])),
             "mlp.json": json.dumps(mlp).encode()}
    man = mf.build_manifest(pages=pages, grid=1, scene_box=[[-1, -1, -1], [1, 1, 1]], centre=[0, 0, 0],
                            half=1.0, patch=P, mlp={"file": "mlp.json", "layers": [11, 3]},
                            background=[0.0, 0.0, 1.0], supersample=2, counts={"kept": 1}, source={}, sizes={})
    files["manifest.json"] = json.dumps(man).encode()
    return write_asset(tmp_path_factory.mktemp("video") / "quad", files)


def _path(width=None, height=None) -> cp.CameraPath:
    kfs = [cp.keyframe_from_c2w(t, cp.look_at(eye, [0, 0, 0], [0, 1, 0]), 50.0)
           for t, eye in ((0.0, [0, 0, 3.0]), (0.6, [0.8, 0.2, 2.6]), (1.2, [1.5, -0.3, 2.4]))]
    return cp.CameraPath(kfs, fps=10.0, duration=1.2, width=width, height=height)


def _decode(path):
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        assert s.codec_context.name == "h264"
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
        return frames, s.codec_context.pix_fmt, s.average_rate


def test_mp4_has_the_frames_size_and_content(quad_asset, tmp_path):
    path = _path(32, 24)
    ticks = []
    info = render_path_video(quad_asset, path.to_json(), tmp_path / "out" / "v.mp4",
                             progress=lambda d, n: ticks.append((d, n)))
    assert info["frames"] == 12 == round(path.duration * path.fps)
    assert ticks[-1] == (12, 12) and len(ticks) == 12
    frames, pix_fmt, rate = _decode(tmp_path / "out" / "v.mp4")
    assert len(frames) == 12 and frames[0].shape == (24, 32, 3)
    assert pix_fmt == "yuv420p" and rate == 10
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["v.mp4"]  # no temporary left
    # the first frame is the reference render of the first camera (lossy, and 4:2:0 chroma
    # smears the sharp edges of a 32 x 24 frame: compare typical pixels and the mean colour)
    asset = load_asset(quad_asset)
    want = np.round(render_asset(asset, path.cameras(32, 24)[0])["rgb"].numpy() * 255)
    err = np.abs(frames[0].astype(float) - want)
    assert np.median(err) <= 3
    np.testing.assert_allclose(frames[0].reshape(-1, 3).mean(0), want.reshape(-1, 3).mean(0), atol=3)
    # the camera moves: the frames differ
    assert np.abs(frames[0].astype(float) - frames[-1]).mean() > 5


def test_spread_order_by_hand():
    from heritage_nerf.render.video import spread_order

    assert spread_order(8) == [0, 4, 2, 6, 1, 5, 3, 7]
    assert spread_order(1) == [0] and spread_order(0) == []
    assert all(sorted(spread_order(n)) == list(range(n)) for n in range(1, 100))
    assert sorted(spread_order(24)[:4]) == [0, 6, 12, 18]  # the first four: a quarter of the path apart


def test_frames_rendered_spread_are_encoded_in_order(quad_asset, tmp_path, monkeypatch):
    import av

    from heritage_nerf.render import video

    # what the encoder is given, frame by frame (a comparison of two decoded encodes is not
    # exact: x264 may take other decisions on the same frames)
    given: list[np.ndarray] = []
    from_ndarray = av.VideoFrame.from_ndarray

    def record(arr, format):
        given.append(arr.copy())
        return from_ndarray(arr, format=format)

    monkeypatch.setattr(av.VideoFrame, "from_ndarray", staticmethod(record))
    path = _path(32, 24)
    render_path_video(quad_asset, path.to_json(), tmp_path / "spread.mp4")
    spread, given[:] = list(given), []
    monkeypatch.setattr(video, "SPREAD_BYTES", 0)  # too little memory: frames in path order
    render_path_video(quad_asset, path.to_json(), tmp_path / "seq.mp4")
    assert len(spread) == len(given) == 12
    # the same frames in the same order, whichever order they were rendered in
    for i, (x, y) in enumerate(zip(spread, given)):
        assert np.array_equal(x, y), f"frame {i} differs"
    assert np.abs(spread[0].astype(float) - spread[-1]).mean() > 5  # (and they are not all one frame)
    a, _, _ = _decode(tmp_path / "spread.mp4")
    b, _, _ = _decode(tmp_path / "seq.mp4")
    assert len(a) == len(b) == 12


def test_size_from_arguments_and_rules(quad_asset, tmp_path):
    info = render_path_video(quad_asset, _path(), tmp_path / "a.mp4", width=16, height=10)
    frames, _, _ = _decode(tmp_path / "a.mp4")
    assert (info["width"], info["height"]) == (16, 10) and frames[0].shape == (10, 16, 3)
    assert video_size(_path()) == (800, 800)
    assert video_size(_path(64, 48)) == (64, 48)
    assert video_size(_path(64, 48), width=32) == (32, 24)
    assert video_size(_path(), height=20) == (20, 20)
    with pytest.raises(VideoError, match="even"):
        video_size(_path(), 31, 20)


def test_a_failed_render_leaves_nothing(quad_asset, tmp_path):
    def boom(done, total):
        if done == 3:
            raise RuntimeError("stop")

    with pytest.raises(RuntimeError):
        render_path_video(quad_asset, _path(16, 16), tmp_path / "v.mp4", progress=boom)
    assert list(tmp_path.iterdir()) == []


def _args(**kw):
    base = dict(asset=None, camera_path=None, out=None, width=None, height=None, device="cpu")
    base.update(kw)
    return argparse.Namespace(**base)


def test_cli_helper(quad_asset, tmp_path, capsys):
    from heritage_nerf.cli.video import add_arguments, run_camera_path

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    ns = parser.parse_args(["--camera-path", "p.json", "--width", "16", "--height", "12"])
    assert (ns.camera_path, ns.width, ns.height) == ("p.json", 16, 12)

    pj = _path(16, 12).save(tmp_path / "p.json")
    assert run_camera_path(_args(asset=str(quad_asset), camera_path=str(pj), out=str(tmp_path / "v.mp4"))) == 0
    assert "wrote 12 frames (16x12" in capsys.readouterr().out
    assert len(_decode(tmp_path / "v.mp4")[0]) == 12

    bad = [
        (_args(camera_path=str(pj), out=str(tmp_path / "x.mp4")), "--asset"),
        (_args(asset=str(quad_asset), camera_path=str(pj), out=str(tmp_path / "x")), "mp4"),
        (_args(asset=str(quad_asset), camera_path=str(tmp_path / "none.json"), out=str(tmp_path / "x.mp4")),
         "no such file"),
        (_args(asset=str(quad_asset), camera_path=str(pj), out=str(tmp_path / "x.mp4"), width=15), "even"),
        (_args(asset=str(tmp_path), camera_path=str(pj), out=str(tmp_path / "x.mp4")), "not a baked asset"),
    ]
    for args, match in bad:
        with pytest.raises(UsageError, match=match):
            run_camera_path(args)
    assert not (tmp_path / "x.mp4").exists()


def test_hnerf_render_camera_path(quad_asset, tmp_path):
    """``hnerf render --asset A --camera-path P --out v.mp4``; a bad size exits 2."""
    from heritage_nerf.cli.main import main

    pj = _path(16, 12).save(tmp_path / "p.json")
    out = tmp_path / "v.mp4"
    assert main(["render", "--asset", str(quad_asset), "--camera-path", str(pj), "--out", str(out),
                 "--width", "20", "--height", "14", "--device", "cpu"]) == 0
    frames, _, _ = _decode(out)
    assert len(frames) == 12 and frames[0].shape == (14, 20, 3)
    assert main(["render", "--asset", str(quad_asset), "--camera-path", str(pj), "--out", str(out),
                 "--width", "21"]) == 2


def test_a_damaged_page_is_named_without_its_path(quad_asset, tmp_path):
    """A render of a damaged asset says which file, never where it lives (issue 30, item 4)."""
    import shutil

    from heritage_nerf.render.asset import AssetError

    bad = tmp_path / "somewhere" / "secret-folder" / "asset"
    shutil.copytree(quad_asset, bad)
    page = next(p for p in sorted(bad.iterdir()) if p.name.endswith("feat1.png"))
    page.write_bytes(page.read_bytes()[:40])
    with pytest.raises(AssetError) as e:
        load_asset(bad)
    msg = str(e.value)
    assert page.name in msg and "unreadable PNG" in msg and "bake the asset again" in msg
    assert "secret-folder" not in msg and str(tmp_path) not in msg
