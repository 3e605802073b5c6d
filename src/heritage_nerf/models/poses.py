"""Camera-pose refinement: a learned SO(3) x R^3 correction of each training camera.

Poses from structure-from-motion or a depth sensor's tracking are off by a fraction of a pixel
to a few pixels; a model asked to agree with every photo at once then blurs what the photos
disagree on (the fox and the redkitchen fit their own training photos only 1.3 dB better than
held-out ones: docs/real-captures.md). Each training image ``i`` gets a rotation vector
``w_i`` (radians) and a translation ``v_i`` (in half-sizes of the training cube, so one
learning rate suits every scene's units), applied to its rays in world space about the camera
centre: ``d' = R(w_i) d``, ``o' = o + s v_i``.

The corrections are taken relative to their mean over the images (as models/appearance does):
a motion common to all cameras moves the whole reconstruction against the held-out cameras,
which keep their given poses, and nothing in the photos can tell it apart from the scene
moving the other way. The shipped asset and every evaluation use the given poses; the
corrections exist only while training (nerfstudio's SO3xR3 camera optimiser is the model).
"""

from __future__ import annotations

import torch
from torch import nn


def rotation(w: torch.Tensor) -> torch.Tensor:
    """``[N, 3, 3]`` rotation matrices of rotation vectors ``w [N, 3]`` (Rodrigues; exact and
    differentiable at 0)."""
    theta2 = (w * w).sum(-1, keepdim=True)[..., None]  # [N, 1, 1]
    small = theta2 < 1e-8
    theta = theta2.clamp(min=1e-16).sqrt()
    # sin(t)/t and (1 - cos t)/t^2, with their series where t is tiny
    a = torch.where(small, 1 - theta2 / 6, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / theta2.clamp(min=1e-16))
    z = torch.zeros_like(w[:, 0])
    k = torch.stack([z, -w[:, 2], w[:, 1], w[:, 2], z, -w[:, 0], -w[:, 1], w[:, 0], z], -1).reshape(-1, 3, 3)
    eye = torch.eye(3, dtype=w.dtype, device=w.device).expand_as(k)
    return eye + a * k + b * (k @ k)


class PoseOffsets(nn.Module):
    """Pose corrections of ``n`` training images (``delta [n, 6]``: rotation vector, translation).

    ``scale``: world length of one unit of translation (the training cube's half-size).
    """

    def __init__(self, n: int, scale: float):
        super().__init__()
        self.delta = nn.Parameter(torch.zeros(n, 6))
        self.scale = float(scale)

    def centred(self) -> torch.Tensor:
        """``[n, 6]`` the corrections relative to their mean."""
        return self.delta - self.delta.mean(0, keepdim=True)

    def forward(self, origins: torch.Tensor, dirs: torch.Tensor, image: torch.Tensor):
        """Rays ``origins, dirs [R, 3]`` of images ``image [R]`` (int64) -> corrected rays."""
        d = self.centred()
        rot = rotation(d[:, :3])  # [n, 3, 3]: a few dozen images, cheap to build every step
        r = rot.index_select(0, image)
        dirs = torch.einsum("rij,rj->ri", r, dirs)
        origins = origins + self.scale * d[:, 3:].index_select(0, image)
        return origins, dirs

    @torch.no_grad()
    def summary(self) -> dict:
        """Size of the corrections: median and largest rotation (degrees) and translation (in
        world units), for the training log."""
        d = self.centred()
        rot = d[:, :3].norm(dim=-1) * (180.0 / torch.pi)
        tr = d[:, 3:].norm(dim=-1) * self.scale
        return {"rotation_deg_median": float(rot.median()), "rotation_deg_max": float(rot.max()),
                "translation_median": float(tr.median()), "translation_max": float(tr.max())}
