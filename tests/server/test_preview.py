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
    assert parse_request({"preview": {"c2w": C2W}})["ratio"] == 0.8  # the default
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
