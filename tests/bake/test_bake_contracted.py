"""A contracted scene bakes to what its binary model shows, from every training camera.

Issue 28: on real captures the asset scored 7 dB below the model it was baked from -- shell
quads the model never traced from one camera stood in front of the object for others, and
parts of quads in cells the search grid had dropped were drawn by the mesh but never seen by
the model. Here the bundled lego is trained as an object in its surroundings (``unbounded``:
the contracted space, whole rays from each camera, the white surroundings in the shell), baked
with the product's settings, and the reference render of the asset (the viewer's maths) is
compared with the binary model's render from training cameras.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "lego_100"


@pytest.fixture(scope="module", params=[0, 9], ids=["background", "sky"])
def contracted_run(tmp_path_factory, request):
    from heritage_nerf.bake import bake_run
    from heritage_nerf.training import train
    from heritage_nerf.training.config import REAL_SCENE_MODEL, REAL_SCENE_SETTINGS

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        base = tmp_path_factory.mktemp("contracted")
        overrides = {**REAL_SCENE_SETTINGS, "max_rays": 1024, "hits_per_step": 8192, "holdout_views": 0,
                     "model": {**REAL_SCENE_MODEL, "sky": request.param}}
        train(SAMPLE, base / "run", preset="tiny", steps=240, downscale=2, device="cpu", kind="unbounded",
              overrides=overrides)
        bake_run(base / "run", base / "asset", device="cpu")
    finally:
        torch.set_num_threads(before)
    return base / "run", base / "asset"


def test_contracted_asset_matches_the_binary_model_from_training_cameras(contracted_run):
    from heritage_nerf.data import load_scene
    from heritage_nerf.eval.metrics import psnr
    from heritage_nerf.models.views import render_view, scene_camera
    from heritage_nerf.render import load_asset, render_asset
    from heritage_nerf.training import load_model

    run, asset_dir = contracted_run
    model, info, _, extra = load_model(run, "cpu")
    assert model.space.kind == "contract" and model.space.chords_before > 0  # whole rays
    asset = load_asset(asset_dir)
    scene = load_scene(SAMPLE, "train", 2)
    worst = 99.0
    for i in range(0, scene.num_images, 20):
        cam = scene_camera(scene, i)
        want = render_view(model, cam, asset.background, binary=True, supersample=2, quantize=True)
        got = render_asset(asset, cam)
        assert float(want["acc_binary"].mean()) > 0.1  # the model shows something
        worst = min(worst, psnr(got["rgb"], want["rgb_binary"]))
        if model.sky is not None:  # the sky's quads close every ray of the asset
            assert float(got["acc"].min()) == 1.0
    assert worst >= 35.0
    assert (asset.manifest["counts"]["sky"] > 0) == (model.sky is not None)
