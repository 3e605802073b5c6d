"""Render whole images of a :class:`FeatureMesh` from a camera (eval, previews, ``hnerf render``)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from heritage_nerf.functional.rays import camera_rays, pixel_grid


@dataclass
class Camera:
    """A pinhole camera (OpenGL axes, see data/scene.py)."""

    c2w: torch.Tensor
    """``[4, 4]`` camera-to-world."""
    intrinsics: torch.Tensor
    """``[4]`` ``(fx, fy, cx, cy)`` in pixels."""
    width: int
    height: int
    distortion: torch.Tensor | None = None
    """``[4]`` OpenCV ``(k1, k2, p1, p2)`` or None."""

    def scaled(self, factor: float) -> "Camera":
        """The same camera at ``factor`` times the resolution."""
        return Camera(self.c2w, self.intrinsics * factor, max(1, round(self.width * factor)),
                      max(1, round(self.height * factor)), self.distortion)


def scene_camera(scene, i: int) -> Camera:
    """Camera of image ``i`` of a :class:`~heritage_nerf.data.scene.Scene`."""
    dist = None if scene.distortion is None else scene.distortion[i]
    return Camera(scene.c2w[i], scene.intrinsics[i], scene.width, scene.height, dist)


def camera_ray_batch(cam: Camera, device, subsample: int = 1):
    """``(origins, dirs)`` ``[H*W*s*s, 3]`` for every (sub-)pixel, raster order."""
    uv = pixel_grid(cam.height, cam.width, device, subsample)
    n = uv.shape[0]
    c2w = cam.c2w.to(device).float()[None].expand(n, 4, 4)
    k = cam.intrinsics.to(device).float()[None].expand(n, 4)
    dist = None if cam.distortion is None else cam.distortion.to(device).float()[None].expand(n, 4)
    return camera_rays(c2w, k, uv, dist)


@torch.no_grad()
def render_view(model, cam: Camera, background: torch.Tensor | None, *, binary: bool = True,
                continuous: bool = False, supersample: int = 1, quantize: bool = False,
                chunk: int = 1 << 14, colour_eps: float = 1e-4, min_alpha: float = 0.0) -> dict[str, torch.Tensor]:
    """Render one view (``colour_eps``, ``min_alpha``: the continuous model's thresholds, as
    :meth:`FeatureMesh.render` takes them; a model trained with others renders as it was
    trained with those).

    Returns ``{"rgb", "depth", "acc"}`` for the continuous model and/or
    ``{"rgb_binary", "depth_binary", "acc_binary"}`` for the binary one: ``[H, W, 3]`` / ``[H, W]``
    float tensors on the CPU.
    """
    dev = model.table.device
    s = supersample if binary else 1
    if continuous and binary and s > 1:  # the two need different sub-sampling: render twice
        a = render_view(model, cam, background, binary=False, continuous=True, chunk=chunk,
                        colour_eps=colour_eps, min_alpha=min_alpha)
        b = render_view(model, cam, background, binary=True, continuous=False, supersample=s,
                        quantize=quantize, chunk=chunk)
        return {**a, **b}
    o, d = camera_ray_batch(cam, dev, s)
    bg = None if background is None else background.to(dev).float()
    parts: dict[str, list[torch.Tensor]] = {}
    step = max(1, chunk // (s * s)) * s * s
    for i in range(0, o.shape[0], step):
        out = model.render(o[i:i + step], d[i:i + step], bg, continuous=continuous, binary=binary,
                           supersample=s, quantize=quantize, early_stop=True, terminate=True,
                           colour_eps=colour_eps, min_alpha=min_alpha)
        for k in ("rgb", "depth", "acc", "rgb_binary", "depth_binary", "acc_binary"):
            if k in out:
                parts.setdefault(k, []).append(out[k].float().cpu())
    h, w = cam.height, cam.width
    res = {}
    for k, v in parts.items():
        x = torch.cat(v)
        res[k] = x.reshape(h, w, 3) if k.startswith("rgb") else x.reshape(h, w)
    return res
