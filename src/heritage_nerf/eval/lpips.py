"""LPIPS v0.1 with the AlexNet backbone (Zhang et al. 2018), in plain torch, offline.

    d(x, y) = sum_l  mean_{h,w}  w_l · ( n(f_l(x)) - n(f_l(y)) )^2

where ``f_l`` are the five ReLU outputs of AlexNet's convolutional trunk applied to the input
after LPIPS's fixed shift/scale, ``n`` divides each feature vector by its L2 norm over channels,
and ``w_l`` are the learned non-negative 1x1 "linear" layers of LPIPS v0.1. Lower is closer.

The weights are read from the cache written by :mod:`heritage_nerf.eval.lpips_weights`.
The backbone is AlexNet: compare it only with numbers that also state AlexNet (nerfstudio,
gsplat); NeRF, mip-NeRF 360 and 3DGS report the VGG variant, which gives different values.
"""

from __future__ import annotations

import threading

import torch
import torch.nn.functional as F
from torch import Tensor, nn

# The LPIPS "scaling layer": inputs in [-1, 1] are mapped to roughly ImageNet-normalised values
# with these constants, which the linear layers were trained against.
_SHIFT = (-0.030, -0.088, -0.188)
_SCALE = (0.458, 0.448, 0.450)

# AlexNet conv strides/paddings (kernel sizes and widths are in ALEX_CONVS); a 3x3/2 max-pool
# follows the first two ReLUs.
_STRIDES = (4, 1, 1, 1, 1)
_PADDINGS = (2, 2, 1, 1, 1)


def to_nchw(img: Tensor) -> Tensor:
    """[H,W,3] or [N,3,H,W] image(s) in [0,1] -> float32 [N,3,H,W] in [0,1]."""
    if img.dim() == 3 and img.shape[-1] == 3:
        img = img.permute(2, 0, 1).unsqueeze(0)
    elif not (img.dim() == 4 and img.shape[1] == 3):
        raise ValueError(f"expected [H,W,3] or [N,3,H,W] image, got shape {tuple(img.shape)}")
    return img.float()


class LPIPS(nn.Module):
    """LPIPS-Alex v0.1 distance as a frozen module.

    ``forward(a, b)`` takes two images of the same shape, each [H,W,3] or [N,3,H,W] with values
    in [0,1], and returns a [N] tensor of distances (N=1 for [H,W,3]). Runs on whatever device
    the module is on; :meth:`distance` moves the module to the input's device first.
    Images must be at least 31 px on each side, or the second max-pool has nothing to pool.
    """

    def __init__(self, weights: dict | None = None):
        """``weights``: arrays as laid out in :mod:`.lpips_weights`; None reads the cache."""
        # Imported here, not at module level: ``python -m heritage_nerf.eval.lpips_weights``
        # imports this package first, and runpy warns if that already loaded the module.
        from heritage_nerf.eval.lpips_weights import ALEX_CONVS, load_weights

        super().__init__()
        w = load_weights() if weights is None else weights
        self.convs = nn.ModuleList()
        self.lins = nn.ModuleList()
        for i, (c_out, c_in, k) in enumerate(ALEX_CONVS):
            conv = nn.Conv2d(c_in, c_out, k, stride=_STRIDES[i], padding=_PADDINGS[i])
            conv.weight.data.copy_(torch.as_tensor(w[f"conv{i}.weight"]))
            conv.bias.data.copy_(torch.as_tensor(w[f"conv{i}.bias"]))
            lin = nn.Conv2d(c_out, 1, 1, bias=False)
            lin.weight.data.copy_(torch.as_tensor(w[f"lin{i}.weight"]))
            self.convs.append(conv)
            self.lins.append(lin)
        self.register_buffer("shift", torch.tensor(_SHIFT).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("scale", torch.tensor(_SCALE).view(1, 3, 1, 1), persistent=False)
        self.requires_grad_(False)
        self.eval()

    def features(self, x: Tensor) -> list[Tensor]:
        """[N,3,H,W] in [-1,1] -> the five ReLU maps [N,C_l,H_l,W_l] used by LPIPS."""
        x = (x - self.shift) / self.scale
        feats = []
        for i, conv in enumerate(self.convs):
            x = F.relu(conv(x))
            feats.append(x)
            if i < 2:
                x = F.max_pool2d(x, kernel_size=3, stride=2)
        return feats

    def forward(self, a: Tensor, b: Tensor) -> Tensor:
        a, b = to_nchw(a), to_nchw(b)
        if a.shape != b.shape:
            raise ValueError(f"LPIPS inputs differ in shape: {tuple(a.shape)} vs {tuple(b.shape)}")
        if min(a.shape[-2:]) < 31:
            raise ValueError(f"LPIPS needs images of at least 31x31, got {tuple(a.shape[-2:])}")
        # One pass over the concatenated batch: half the kernel launches of two passes.
        feats = self.features(torch.cat([a, b]) * 2.0 - 1.0)
        n = a.shape[0]
        total = a.new_zeros(n)
        for f, lin in zip(feats, self.lins):
            f = _unit_normalise(f)
            diff = (f[:n] - f[n:]) ** 2  # [N,C,h,w]
            total = total + lin(diff).mean(dim=(1, 2, 3))  # 1x1 conv -> [N,1,h,w] -> mean
        return total

    @torch.no_grad()
    def distance(self, a: Tensor, b: Tensor) -> Tensor:
        """``forward`` without autograd, on ``a``'s device. Returns [N]."""
        self.to(a.device)
        return self(a, b.to(a.device))


def _unit_normalise(f: Tensor, eps: float = 1e-10) -> Tensor:
    """Divide each [C] feature vector by its L2 norm; eps (as in LPIPS) keeps zeros finite."""
    return f / (f.pow(2).sum(dim=1, keepdim=True).sqrt() + eps)


_shared: dict[str, LPIPS] = {}
_lock = threading.Lock()


def shared_lpips(device: torch.device | str = "cpu") -> LPIPS:
    """One lazily built LPIPS model per device, reused by :func:`lpips_distance` and metrics."""
    key = str(torch.device(device))
    with _lock:
        if key not in _shared:
            _shared[key] = LPIPS().to(key)
        return _shared[key]


def lpips_distance(pred: Tensor, gt: Tensor, model: LPIPS | None = None) -> float:
    """LPIPS-Alex distance of two [H,W,3] images in [0,1] (mean over N for [N,3,H,W])."""
    model = shared_lpips(pred.device) if model is None else model
    return float(model.distance(pred, gt).mean())
