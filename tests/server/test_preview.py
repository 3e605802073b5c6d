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


def test_ratio_rule_waits_until_the_next_render_fits():
    lp = LivePreview(lambda: None, lambda ev, frame: None)
    lp._add(9.0, 1.0)  # 10 % of recent time rendering
    assert lp.share() == pytest.approx(0.1, abs=1e-3)
    assert lp._share_after(1.0) > 0.1  # at r = 0.9 one more 1-s render would exceed the bound: wait
    assert lp._share_after(1.0) <= 0.5  # at r = 0.5 it fits
    lp._add(30.0, 0.0)  # training alone for a while: old rendering decays out of the window
    assert lp._share_after(1.0) < 0.1
