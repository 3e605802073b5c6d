"""Per-image colour correction: identity at the start, the affine map by hand, the penalty."""

import torch

from heritage_nerf.models.appearance import Appearance


def test_starts_as_identity():
    app = Appearance(3)
    rgb = torch.rand(5, 3)
    assert torch.equal(app(rgb, torch.tensor([0, 1, 2, 0, 1])), rgb)
    assert app.penalty().item() == 0.0


def test_affine_map_by_hand():
    app = Appearance(2)
    with torch.no_grad():
        app.delta[1] = torch.tensor([[0.5, 0.0, 0.0, 0.1],   # r' = r + 0.5 r + 0.1
                                     [0.0, 0.0, 0.0, 0.0],
                                     [0.0, 1.0, 0.0, -0.2]])  # b' = b + g - 0.2
    rgb = torch.tensor([[0.2, 0.4, 0.6], [0.2, 0.4, 0.6]])
    out = app(rgb, torch.tensor([0, 1]))
    assert torch.allclose(out[0], rgb[0])
    assert torch.allclose(out[1], torch.tensor([0.2 * 1.5 + 0.1, 0.4, 0.6 + 0.4 - 0.2]))
    assert abs(app.penalty().item() - (0.25 + 0.01 + 1.0 + 0.04) / 24) < 1e-7
