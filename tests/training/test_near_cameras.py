"""training/carve.near_cameras and the near-camera gradient scaling of FeatureMesh.render."""

from __future__ import annotations

import torch

from heritage_nerf.models.feature_mesh import FeatureMesh, ModelConfig
from heritage_nerf.models.space import BoxSpace, ContractedSpace
from heritage_nerf.training.carve import near_cameras


def test_near_cameras_in_a_box_hand_values():
    # 4^3 cells of side 0.5 over [-1, 1]^3; a camera at the centre of cell (1, 1, 1)
    space = BoxSpace([0, 0, 0], 1.0, 4)
    cam = torch.tensor([[-0.25, -0.25, -0.25]])
    near = near_cameras(space, cam, 0.2).reshape(4, 4, 4)
    assert near.sum() == 1 and near[1, 1, 1]
    # 0.3 reaches the 6 face neighbours (0.25 away) but not the edge ones (0.354)
    near = near_cameras(space, cam, 0.3).reshape(4, 4, 4)
    assert near.sum() == 7 and near[0, 1, 1] and near[1, 2, 1] and not near[0, 0, 1]


def test_near_cameras_reach_a_large_shell_cell_holding_the_camera():
    space = ContractedSpace([0, 0, 0], 1.0, 8, 2, far=16.0)
    cam = torch.tensor([[5.0, 0.1, 0.1]])  # in the shell, 5 box radii out
    near = near_cameras(space, cam, 1e-3)
    assert near.sum() >= 1
    u = space.to_grid(cam)[0].floor().long()
    assert near.reshape(12, 12, 12)[u[0], u[1], u[2]]
    assert not near.reshape(12, 12, 12)[6, 6, 6]  # the box's centre is far from it


def test_near_gradient_scales_only_the_near_hits():
    cfg = ModelConfig(resolution=8, feature_dim=4, hidden=8, init_opacity=0.3)
    o = torch.tensor([[0.0, 0.0, -3.0], [0.0, 0.0, -3.0]])
    d = torch.tensor([[0.05, 0.0, 1.0], [0.0, 0.05, 1.0]])
    d = d / d.norm(dim=-1, keepdim=True)
    grads = []
    for t0 in (0.0, 1e-3, 100.0):
        torch.manual_seed(0)
        m = FeatureMesh(cfg, [0, 0, 0], 1.0)
        out = m.render(o, d, torch.zeros(3), binary=False, grad_near=t0)
        assert out["hits"] > 0
        out["rgb"].sum().backward()
        grads.append(m.table.grad.clone())
    assert torch.allclose(grads[0], grads[1])  # every hit is further than 1e-3: unchanged
    # hits 2-4 units from the camera, t0 = 100: gradients scaled by (t / 100)^2 < 0.002
    assert grads[2].abs().max() < 0.002 * grads[0].abs().max() and grads[2].abs().max() > 0


def test_free_before_object_marks_the_stretch_in_front_of_the_box_only():
    from heritage_nerf.training.carve import free_before_object

    space = ContractedSpace([0, 0, 0], 1.0, 8, 4, far=16.0)  # 16^3: box cells 4..11
    # a camera 3 box radii out on +z looking at the centre (OpenGL: looks along -z)
    c2w = torch.eye(4)[None].clone()
    c2w[0, 2, 3] = 3.0
    intr = torch.tensor([[8.0, 8.0, 4.0, 4.0]])  # 8x8 px, ~53 degrees: the box fills the view
    free = free_before_object(space, c2w, intr, 8, 8, margin=0.0, stride=1).reshape(16, 16, 16)
    box = torch.zeros(16, 16, 16, dtype=torch.bool)
    box[4:12, 4:12, 4:12] = True
    assert not (free & box).any()  # nothing inside the box
    assert free[7, 7, 12:].any() and free[8, 8, 12:].any()  # the shell on the camera's side
    assert not free[:, :, :4].any()  # nothing behind the box
    # the camera's own cell is crossed (its rays start there)
    u = space.to_grid(c2w[0, :3, 3][None])[0].floor().long()
    assert free[u[0], u[1], u[2]]
    # a margin keeps the shell cells that touch the box face
    kept = free_before_object(space, c2w, intr, 8, 8, margin=0.3, stride=1).reshape(16, 16, 16)
    assert free[7, 7, 12] and not kept[7, 7, 12]
