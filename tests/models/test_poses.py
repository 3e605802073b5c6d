"""models/poses: the SO(3) x R^3 camera corrections by hand, and their gradient path."""

import math

import torch

from heritage_nerf.models.poses import PoseOffsets, rotation


def test_rotation_by_hand():
    r = rotation(torch.tensor([[0.0, 0.0, math.pi / 2], [0.0, 0.0, 0.0], [1e-6, 0.0, 0.0]]))
    assert torch.allclose(r[0] @ torch.tensor([1.0, 0.0, 0.0]), torch.tensor([0.0, 1.0, 0.0]), atol=1e-6)
    assert torch.allclose(r[1], torch.eye(3))
    # a tiny rotation about x: y -> y + 1e-6 z
    assert torch.allclose(r[2] @ torch.tensor([0.0, 1.0, 0.0]), torch.tensor([0.0, 1.0, 1e-6]), atol=1e-9)
    assert torch.allclose(r[0] @ r[0].T, torch.eye(3), atol=1e-6)


def test_rotation_gradient_at_zero_is_the_cross_product():
    w = torch.zeros(1, 3, requires_grad=True)
    d = torch.tensor([0.0, 0.0, 1.0])
    (rotation(w)[0] @ d)[0].backward()  # x of R d: d/dw = (e_x x ...) -> w_y
    assert w.grad.tolist() == [[0.0, 1.0, 0.0]]


def test_starts_as_identity_and_a_shared_motion_does_nothing():
    p = PoseOffsets(3, scale=2.0)
    o, d = torch.rand(6, 3), torch.nn.functional.normalize(torch.rand(6, 3), dim=-1)
    img = torch.tensor([0, 1, 2, 0, 1, 2])
    o2, d2 = p(o, d, img)
    assert torch.equal(o2, o) and torch.equal(d2, d)
    with torch.no_grad():
        p.delta[:] = torch.tensor([0.1, -0.2, 0.3, 1.0, 2.0, 3.0])  # the same for every camera
    o2, d2 = p(o, d, img)
    assert torch.allclose(o2, o, atol=1e-6) and torch.allclose(d2, d, atol=1e-6)


def test_translation_by_hand():
    p = PoseOffsets(2, scale=2.0)
    with torch.no_grad():
        p.delta[1, 3:] = torch.tensor([0.5, 0.0, 0.0])  # relative to the mean: +-0.25 units = +-0.5 world
    o = torch.zeros(2, 3)
    d = torch.tensor([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    o2, d2 = p(o, d, torch.tensor([0, 1]))
    assert o2.tolist() == [[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0]]
    assert torch.equal(d2, d)
    s = p.summary()
    assert abs(s["translation_max"] - 0.5) < 1e-6 and s["rotation_deg_max"] == 0.0


def _photo_scene():
    """3 random 6x6 photos of a real scene (no background, no masks) around a unit box."""
    from heritage_nerf.data.scene import Scene

    g = torch.Generator().manual_seed(0)
    n = 3
    c2w = torch.eye(4).expand(n, 4, 4).clone()
    c2w[:, 2, 3] = 3.0
    c2w[1, 0, 3], c2w[2, 1, 3] = 0.3, -0.3
    return Scene(images=torch.rand(n, 6, 6, 3, generator=g), c2w=c2w,
                 intrinsics=torch.tensor([[6.0, 6.0, 3.0, 3.0]] * n), names=["a", "b", "c"],
                 scene_box=torch.tensor([[-1.0] * 3, [1.0] * 3]))


def test_trainer_refines_poses_while_opacity_trains_and_not_after():
    from heritage_nerf.models.feature_mesh import ModelConfig
    from heritage_nerf.training.config import TrainConfig
    from heritage_nerf.training.trainer import Trainer

    cfg = TrainConfig(model=ModelConfig(resolution=8, feature_dim=4, hidden=8, texture_levels=2,
                                        texture_log2_table=8, init_opacity=0.3),
                      steps=4, carve_resolution=0, stage1_end=0.5, stage2_end=0.5, min_rays=64, max_rays=64,
                      pose_refine=True, frustum_cull=False, patch_from_photos=False)
    tr = Trainer(_photo_scene(), cfg, "cpu")
    assert tr.poses is not None and tr.model.ray_gradients
    tr.train_step()  # stage 1
    moved = tr.poses.delta.detach().clone()
    assert tr.poses.delta.grad is not None and float(tr.poses.delta.grad.abs().sum()) > 0
    assert float(moved.abs().sum()) > 0
    tr.step = 3  # the last stage: opacity frozen, poses kept as they are
    tr.train_step()
    assert tr.stage == 3 and torch.equal(tr.poses.delta.detach(), moved)
    off = Trainer(_photo_scene(), TrainConfig(model=cfg.model, steps=4, carve_resolution=0), "cpu")
    assert off.poses is None and not off.model.ray_gradients
