"""Per-image colour correction, used only while training on real photos.

Photos of one capture differ in exposure and white balance (auto-exposure, clouds passing). A
model asked to reproduce every photo exactly spends its capacity on those differences -- as
view-dependent colour or as floaters in front of some cameras. Each training image ``i`` gets an
affine colour map ``c' = c + D_i [c; 1]`` (``D_i`` a ``3 x 4`` matrix, zero at the start) applied
to the rendered colour before the loss. The maps are taken relative to their mean over the images
(``D_i - mean_j D_j``): otherwise a correction common to all photos is free to take over the
colours (LLFF fern, 5 min: every view rendered olive, 15.5 dB), and the model the asset ships
renders without it. A small L2 penalty keeps the maps near identity. The shipped asset, evaluation
and previews render the model without any correction: one consistent appearance.
"""

from __future__ import annotations

import torch
from torch import nn


class Appearance(nn.Module):
    """Affine colour corrections of ``n`` training images (``delta [n, 3, 4]``)."""

    def __init__(self, n: int):
        super().__init__()
        self.delta = nn.Parameter(torch.zeros(n, 3, 4))

    def forward(self, rgb: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
        """``rgb [R, 3]`` rendered colours of rays from images ``image [R]`` (int64) -> corrected
        ``[R, 3]``: ``rgb + (D[image] - mean(D)) @ [rgb, 1]``."""
        d = (self.delta - self.delta.mean(0, keepdim=True)).index_select(0, image)
        return rgb + torch.einsum("rij,rj->ri", d[:, :, :3], rgb) + d[:, :, 3]

    def penalty(self) -> torch.Tensor:
        """Mean squared entry of ``D`` (0 for the identity correction)."""
        return (self.delta ** 2).mean()
