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
