"""The evaluation's verdict advice says only what is true of the capture and the training."""

from __future__ import annotations

from heritage_nerf.server.evaluate import verdict

FAIR = {"psnr": 22.5, "ssim": 0.8, "lpips": 0.1}


def test_advice_follows_the_capture_report_and_the_training_time():
    photos = verdict(FAIR, {"images_in": 11, "images_registered": 9}, {"elapsed": 300.0}, True)
    assert photos["label"] == "fair"
    assert any(a.startswith("2 of 11 photos could not be placed") for a in photos["advice"])
    assert any(a.startswith("Training had 5 minutes") for a in photos["advice"])
    # a posed scene came with its cameras: nothing "could not be placed"; 11 s is not "0 minutes"
    posed = verdict(FAIR, {"source": "scene", "images_in": 135}, {"elapsed": 11.0}, True)
    assert not any("could not be placed" in a for a in posed["advice"])
    assert any(a.startswith("Training had 11 seconds") for a in posed["advice"])
    good = verdict({"psnr": 30.0, "ssim": 0.9, "lpips": 0.05}, {"images_in": 11, "images_registered": 9},
                   {"elapsed": 30.0}, True)
    assert good["label"] == "good" and good["advice"] == []


def test_a_held_out_photo_far_below_the_others_is_named():
    views = [{"name": "100_7100.JPG", "psnr": 8.78}, {"name": "100_7108.JPG", "psnr": 17.99}]
    v = verdict({"psnr": 13.38, "ssim": 0.47}, {"images_in": 11, "images_registered": 11}, {"elapsed": 520.0},
                True, per_view=views)
    named = [a for a in v["advice"] if a.startswith("100_7100.JPG scored 8.8 dB against 18.0 dB")]
    assert len(named) == 1 and "Take more photos around where it was taken" in named[0]
    close = [{"name": "a", "psnr": 20.0}, {"name": "b", "psnr": 24.0}]  # 4 dB apart: no outlier
    assert not any("scored" in a for a in verdict(FAIR, {}, {}, True, per_view=close)["advice"])
