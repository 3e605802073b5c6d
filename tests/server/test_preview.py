"""Preview requests: validation, column-major c2w, and the ratio rule (in-process, no training)."""

from __future__ import annotations

import pytest

from heritage_nerf.server.preview import LivePreview, PreviewError, parse_request

C2W = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0.5, -1.0, 3.0, 1]  # column-major: translation last


def test_request_is_checked_and_c2w_read_column_major():
    req = parse_request({"preview": {"c2w": C2W, "fovY": 45, "width": 64, "output": "depth", "model": "binary"},
                         "ratio": 0.5})
    assert [row[3] for row in req["c2w"][:3]] == [0.5, -1.0, 3.0]
    assert (req["width"], req["height"], req["output"], req["model"], req["ratio"]) == (64, 64, "depth", "binary", 0.5)
    assert parse_request({"preview": {"c2w": C2W}})["ratio"] == 0.9  # the default
    bad = [({"preview": {"c2w": C2W[:15]}}, "16"), ({"preview": {"c2w": C2W, "width": 5000}}, "width"),
           ({"preview": {"c2w": C2W, "output": "normals"}}, "output"), ({"preview": {"c2w": C2W}, "ratio": 0}, "ratio"),
           ({"nothing": 1}, "preview"), ({"preview": {"c2w": C2W, "fovY": 0}}, "fovY")]
    for msg, word in bad:
        with pytest.raises(PreviewError, match=word):
            parse_request(msg)


def test_ratio_rule_is_a_token_bucket():
    lp = LivePreview(lambda: None, lambda ev, frame: None)
    lp.pending, lp.ratio = {"any": 1}, 0.9
    assert lp.may_render()  # the first request runs at once
    lp.spend(1.0)  # a 1-s render: a debt of 1 s of rendering = 9 s of training at r = 0.9
    lp.earn(8.0)
    assert not lp.may_render()
    lp.earn(2.0)
    assert lp.may_render()
    lp.spend(1.0)
    lp.earn(1000.0)  # a long quiet spell buys at most one render in advance
    assert lp.credit == 1.0
    # over many back-to-back requests the share follows 1 - r
    for r in (0.5, 0.9):
        lp = LivePreview(lambda: None, lambda ev, frame: None)
        lp.pending, lp.ratio = {"any": 1}, r
        train = render = 0.0
        for _ in range(2000):
            dt = 0.05  # one sink call every 50 ms of training
            train += dt
            lp.earn(dt)
            if lp.may_render():
                lp.spend(0.3)
                render += 0.3
        assert abs(render / (train + render) - (1 - r)) < 0.02


LEGO = __import__("pathlib").Path(__file__).resolve().parents[2] / "samples" / "lego_100"


def _tiny_trainer(downscale: int = 4):
    from heritage_nerf.data import load_scene
    from heritage_nerf.training.config import preset
    from heritage_nerf.training.trainer import Trainer

    return Trainer(load_scene(LEGO, "train", downscale), preset("tiny"), "cpu")


def test_a_view_request_renders_that_photos_camera_and_scores_it():
    import io

    import numpy as np
    import torch
    from PIL import Image

    req = parse_request({"preview": {"c2w": C2W, "width": 20, "view": {"split": "train", "index": 3}}})
    assert req["view"] == {"split": "train", "index": 3}
    for bad in ({"split": "val", "index": 0}, {"index": -1}, {"index": 1.5}, {"split": "train"}, "0"):
        with pytest.raises(PreviewError, match="view"):
            parse_request({"preview": {"c2w": C2W, "view": bad}})
    trainer = _tiny_trainer()
    events = []
    queue = [{"preview": {"c2w": C2W, "width": 20, "view": {"split": "train", "index": 3}}, "ratio": 0.5},
             {"preview": {"c2w": C2W, "width": 16, "view": {"split": "test", "index": 1}}, "ratio": 0.5},
             {"preview": {"c2w": C2W, "width": 16, "view": {"split": "test", "index": 999}}, "ratio": 0.5}]
    lp = LivePreview(lambda: queue.pop(0) if queue else None, lambda ev, frame: events.append((ev, frame)),
                     scene=LEGO, downscale=4)
    lp.attach(trainer)
    for step in range(3):
        lp.credit = 0.0  # enough credit for each request (the ratio is tested below)
        lp.tick(step)
    previews = [(e, f) for e, f in events if e["type"] == "preview"]
    assert len(previews) == 2
    ev, frame = previews[0]
    assert ev["view"] == {"split": "train", "index": 3} and ev["held_out"] is False
    img = np.asarray(Image.open(io.BytesIO(frame)).convert("RGB"), np.float32) / 255
    assert img.shape == (20, 20, 3)  # lego at 1/4 is 25 x 25: scaled to the 20 px asked for
    photo = torch.nn.functional.interpolate(trainer.images[3].permute(2, 0, 1)[None], size=(20, 20),
                                            mode="area")[0].permute(1, 2, 0).numpy()
    mse = float(((img - photo) ** 2).mean())
    assert ev["psnr"] == pytest.approx(-10 * np.log10(mse), abs=0.2)  # 8-bit PNG against float: close
    assert previews[1][0]["held_out"] is True and previews[1][0]["view"]["split"] == "test"
    errors = [e for e, _ in events if e["type"] == "error"]
    assert len(errors) == 1 and "held-out views are 0.." in errors[0]["message"]


def test_reported_share_is_measured_over_whole_cycles():
    import time

    trainer = _tiny_trainer(8)
    shown = []
    for ratio in (0.8, 0.5):
        req = {"preview": {"c2w": C2W, "width": 24, "output": "rgb"}, "ratio": ratio}
        feed = {"once": req}  # one request first: training must then pay off its debt
        lp = LivePreview(lambda: feed.get("always") or feed.pop("once", None),
                         lambda ev, frame: shown.append((ratio, ev)) if ev["type"] == "preview" else None)
        lp.attach(trainer)
        lp.tick(0)  # the first render runs at once (and is slow: first use); training then pays for it
        assert lp.frames == 1 and lp.credit < 0
        while lp.credit < 0:
            time.sleep(0.01)
            lp.tick(0)
        assert lp.frames == 1  # nothing asked for meanwhile
        feed["always"] = req
        # from here on, back-to-back requests; credit earned before the reset is dropped with it
        lp.train_total = lp.render_total = lp.credit = 0.0
        t0 = time.monotonic()
        while time.monotonic() - t0 < 4.0:
            time.sleep(0.01)  # "training" between two sink calls
            lp.tick(0)
        assert lp.frames >= 3
        total = lp.render_total / (lp.render_total + lp.train_total)
        assert total <= (1 - ratio) + 0.03 and total >= (1 - ratio) * 0.5  # held to 1 - r, and close to it
    for ratio, ev in shown:
        assert ev["render_share"] <= (1 - ratio) + 0.03 and ev["render_share_total"] <= (1 - ratio) + 0.03


def test_depth_and_opacity_previews_render_as_grey_images():
    import numpy as np

    from heritage_nerf.server.preview import render_preview

    trainer = _tiny_trainer(8)
    for output in ("depth", "opacity"):
        req = parse_request({"preview": {"c2w": C2W, "width": 16, "output": output, "model": "binary"}})
        img, rgb = render_preview(trainer, req)
        assert rgb is None and img.shape == (16, 16, 3) and img.dtype == np.uint8
        assert (img[..., 0] == img[..., 1]).all() and (img[..., 1] == img[..., 2]).all()  # one channel, grey
