"""Defaults from the data and the machine (training/auto.py, server/plan.py) and the stage clock
that turns measured rates into fractions and ETAs (server/progress.py). In-process, no server."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from heritage_nerf.server import plan
from heritage_nerf.server.progress import StageClock, finite, job_progress
from heritage_nerf.training.auto import Machine, choose_downscale, choose_training, peek_scene, target_side

LEGO = Path(__file__).resolve().parents[2] / "samples" / "lego_100"
CPU2 = Machine("cpu", 2, 16 << 30)
GPU = Machine("cuda", 16, 80 << 30)


def test_training_resolution_follows_the_presets_texel_budget():
    assert target_side("fast") == 400  # 1.25 x 64 cells x 5 texels
    c = choose_training(1600, 1202, 9, CPU2)
    assert (c.preset, c.downscale, c.width, c.height) == ("fast", 4, 400, 300)
    assert "400" in c.choices[1].why and not c.choices[1].given
    assert choose_training(100, 100, 100, CPU2).downscale == 1  # the lego sample: full size
    assert choose_training(1920, 1080, 50, CPU2).downscale == 5  # 384 px: within 15 % of 400
    assert choose_training(460, 300, 5, CPU2).downscale == 1  # just within the tolerance
    assert choose_training(1600, 1200, 9, GPU).preset == "quality"


def test_given_values_are_kept_and_marked():
    c = choose_training(1600, 1200, 9, CPU2, preset="tiny", downscale=2, minutes=3)
    assert (c.preset, c.downscale, c.minutes) == ("tiny", 2, 3)
    assert all(ch.given and ch.why == "as given" for ch in c.choices)
    with pytest.raises(KeyError, match="unknown preset"):
        choose_training(100, 100, 1, CPU2, preset="huge")


def test_memory_guard_raises_the_downscale():
    d, why = choose_downscale(1600, 1200, 1000, "fast", memory_bytes=2 << 30)
    assert d > 4 and "memory" in why
    assert 1000 * (1600 // d) * (1200 // d) * 12 <= 0.25 * (2 << 30)


def test_peek_scene_reads_headers_only():
    assert peek_scene(LEGO) == (100, 100, 100)
    from heritage_nerf.data import SceneError

    with pytest.raises(SceneError):
        peek_scene(LEGO / "nowhere")


def test_default_budget_and_capture_ladder():
    assert plan.default_budget(11)[0] == pytest.approx(10.25)
    assert plan.default_budget(50)[0] == pytest.approx(20.0)
    assert plan.default_budget(10_000)[0] == 40.0
    cap, est, choices = plan.plan_capture([(2832, 2128)] * 11, 600, CPU2)
    assert cap["matcher"] == "exhaustive" and cap["max_size"] % 400 == 0  # an integer training downscale
    assert est <= plan.CAPTURE_SHARE * 600
    # many photos in a short budget: the cheapest rung, then the sequential matcher
    cap, est, _ = plan.plan_capture([(1080, 1920)] * 200, 600, CPU2)
    assert cap["max_features"] == 2048 and cap["matcher"] == "sequential"
    exhaustive = plan.capture_seconds(200, 1080, 1920, cap["max_size"], 2048, "exhaustive", CPU2)
    assert est < exhaustive / 3
    cap, _, choices = plan.plan_capture([(2832, 2128)] * 11, 600, CPU2, max_size=800, max_features=1024)
    assert (cap["max_size"], cap["max_features"]) == (800, 1024)
    assert [c.given for c in choices if c.name in ("max_size", "max_features")] == [True, True]


def test_training_gets_what_the_budget_leaves():
    s, est, choices = plan.plan_training(9, 2, 1600, 1202, 600.0, CPU2, frames=24, video_size=256)
    assert (s["preset"], s["downscale"]) == ("fast", 4)
    train = 60 * s["minutes"]
    total = train + est["bake"] + est["evaluate"] + est["render"] + plan.RATES["fixed"]
    assert total <= 600.0 and total > 600.0 - 60  # spends the budget, to the tenth of a minute
    assert est["bake"] == pytest.approx(plan.BAKE_SHARE * train)
    assert "budget leaves" in choices[2].why
    s, _, choices = plan.plan_training(9, 2, 1600, 1202, 30.0, CPU2, frames=24, video_size=256)
    assert s["minutes"] == plan.MIN_TRAIN_MINUTES and "spent" in choices[2].why
    s, est, choices = plan.plan_training(9, 2, 1600, 1202, 600.0, CPU2, frames=24, video_size=256, steps=500)
    assert s["minutes"] is None and est["bake"] is None and "500 steps" in choices[2].why


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_stage_clock_eta_from_measured_rates():
    t = Clock()
    c = StageClock(100.0, {"a": 1.0, "b": 3.0}, now=t)
    assert c.remaining() == 100.0 and c.fraction() == 0.0  # nothing measured: the plan
    c.phase("a", 0, 10)
    t.t = 10.0
    c.phase("a", 5, 10)  # half of a in 10 s: 10 s left of it, b planned 75 s
    assert c.remaining() == pytest.approx(10 + 75)
    t.t = 20.0
    c.phase("b", 0, 30)  # a took 20 s against 25 planned: b scaled by 0.8
    assert c.remaining() == pytest.approx(75 * 0.8)
    t.t = 50.0
    c.phase("b", 10, 30)  # b's own rate: 30 s for 10 units, 60 s left
    assert c.remaining() == pytest.approx(60.0)
    assert c.fraction() == pytest.approx(50 / 110)
    c.phase("unplanned", 1, 2)  # a phase the plan did not list is accepted
    assert c.remaining() is not None


def test_stage_clock_without_plan_and_with_direct_reports():
    t = Clock()
    c = StageClock(None, {"x": 1.0, "y": 1.0}, now=t)
    assert c.remaining() is None
    c.phase("x", 1, 4)
    t.t = 4.0
    c.phase("x", 2, 4)  # x: 8 s long by its rate, so y (same weight) another 8 s
    assert c.remaining() == pytest.approx(4 + 8)
    d = StageClock(60.0, now=t)
    d.report(0.25, float("nan"))  # the trainer's ETA unknown: from its fraction
    t.t = 14.0
    assert d.remaining() == pytest.approx(10 * 3)
    d.report(0.5, 12.0)
    assert d.remaining() == 12.0 and d.fraction() == 0.5


def test_job_progress_adds_the_stages_to_come():
    t = Clock()
    c = StageClock(30.0, {"p": 1.0}, now=t)
    c.phase("p", 0, 2)
    t.t = 10.0
    c.phase("p", 1, 2)
    jp = job_progress(["process", "train", "bake"], "train", c, {"process": 40.0}, {"train": 30.0, "bake": 20.0})
    assert jp["eta"] == pytest.approx(10 + 20)
    assert jp["fraction"] == pytest.approx(50 / 80)
    assert [s["state"] for s in jp["stages"]] == ["done", "running", "pending"]
    unknown = job_progress(["process", "train"], "process", c, {}, {"train": None})
    assert unknown["eta"] is None and 0 <= unknown["fraction"] <= 1
    done = job_progress(["process"], None, None, {"process": 3.0}, {})
    assert done["fraction"] == 1.0 and done["eta"] == 0.0


def test_finite_never_gives_nan():
    assert finite(float("nan")) is None and finite(float("inf")) is None and finite("x") is None
    assert finite(2) == 2.0 and not math.isnan(finite(0.0))


def test_a_lone_training_job_keeps_the_presets_minutes_unless_given_a_budget():
    s, est, choices = plan.plan_training(9, 2, 1600, 1202, 600.0, CPU2, frames=24, video_size=256, later=(),
                                         budgeted=False)
    assert s["minutes"] == 5.0 and est == {} and "preset's own" in choices[2].why
    s, est, _ = plan.plan_training(9, 2, 1600, 1202, 600.0, CPU2, frames=24, video_size=256, later=())
    assert 9.0 <= s["minutes"] <= 10.0 and est == {}  # the whole budget, no later stages to leave time for
