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
        app.delta[1] = torch.tensor([[0.5, 0.0, 0.0, 0.1],   # D: r' = r + 0.5 r + 0.1
                                     [0.0, 0.0, 0.0, 0.0],
                                     [0.0, 1.0, 0.0, -0.2]])  # b' = b + g - 0.2
    rgb = torch.tensor([[0.2, 0.4, 0.6], [0.2, 0.4, 0.6]])
    out = app(rgb, torch.tensor([0, 1]))
    # relative to the mean map D/2: image 1 gets +D/2, image 0 gets -D/2
    # D/2 [rgb; 1] = (0.25 * 0.2 + 0.05, 0, 0.5 * 0.4 - 0.1) = (0.1, 0, 0.1)
    half = torch.tensor([0.1, 0.0, 0.1])
    assert torch.allclose(out[1], rgb[1] + half)
    assert torch.allclose(out[0], rgb[0] - half)
    assert abs(app.penalty().item() - (0.25 + 0.01 + 1.0 + 0.04) / 24) < 1e-7


def test_a_correction_shared_by_all_images_does_nothing():
    app = Appearance(3)
    with torch.no_grad():
        app.delta[:] = torch.randn(3, 4)  # the same map for every photo
    rgb = torch.rand(6, 3)
    assert torch.allclose(app(rgb, torch.tensor([0, 1, 2, 0, 1, 2])), rgb, atol=1e-6)
