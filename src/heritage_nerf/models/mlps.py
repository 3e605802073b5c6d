"""The three small MLPs on interpolated hash features.

- opacity ``F -> hidden -> 1`` (sigmoid in the caller),
- texture feature ``F -> hidden -> 8`` (sigmoid: the 8 values baked into the two RGBA textures),
- colour ``(8 features, 3 view direction) -> 16 -> 16 -> 3`` by default: exactly the network
  the browser runs in its fragment shader, exported with :meth:`ColourMLP.export`.
"""

from __future__ import annotations

import torch
from torch import nn


class MLP(nn.Module):
    """Linear layers with ReLU between them (none after the last)."""

    def __init__(self, sizes: list[int], out_bias: float = 0.0):
        super().__init__()
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:]))
        nn.init.constant_(self.layers[-1].bias, out_bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i + 1 < len(self.layers):
                x = torch.relu(x)
        return x


class ColourMLP(MLP):
    """View-dependent colour ``sigmoid(MLP([f, d]))`` from 8-d features ``f`` and unit direction ``d``."""

    def __init__(self, feature_dim: int = 8, hidden: int = 16, layers: int = 2):
        super().__init__([feature_dim + 3] + [hidden] * layers + [3])
        self.feature_dim = feature_dim

    def rgb(self, features: torch.Tensor, dirs: torch.Tensor) -> torch.Tensor:
        """``features [M, 8]``, ``dirs [M, 3]`` -> ``[M, 3]`` colour in (0, 1)."""
        return torch.sigmoid(self(torch.cat([features, dirs], dim=-1)))

    def export(self) -> dict:
        """Weights as the viewer's ``mlp.json`` expects: ``{i}_weights`` is ``[in][out]``
        (the transpose of torch's ``[out, in]``), ``{i}_bias`` is ``[out]``."""
        out = {}
        for i, layer in enumerate(self.layers):
            out[f"{i}_weights"] = layer.weight.detach().cpu().double().T.tolist()
            out[f"{i}_bias"] = layer.bias.detach().cpu().double().tolist()
        return out
