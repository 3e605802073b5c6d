"""The maths of the published MobileNeRF web viewers, in torch, on an exported folder: the check
that the export renders there as our reference renderer renders the asset (tests/export).

It reuses the reference renderer's pieces (render/raster ``cast`` for depth test + discard,
render/reference ``texel_index`` and ``colour_mlp``, render/asset ``parse_obj`` / ``load_mlp``)
and changes only what those viewers do differently:

- the G-buffer is cleared to ``(0, 0, 0, 0.5)`` and rendered at 2x; the resolve samples it
  bilinearly at each pixel centre, i.e. averages the 4 sub-samples with the uncovered ones as
  zero features, zero direction and alpha 0.5;
- a pixel is background (white) when that averaged coverage alpha is below 0.6 (no sub-sample
  covered); otherwise coverage ``c = 2a - 1 = n / 4`` and both feature alphas read ``2a - 1``;
- the MLP input is ``(mean features, S @ mean direction)``, the direction mean *not* normalised
  and ``S`` the viewer's swizzle of the OBJ-space ray direction (``camera -> point``);
- ``rgb = c * sigmoid(MLP) + (1 - c) * white``.

Not modelled: the viewers' mediump floats and their near / far clipping (the test cameras see
the whole object).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from heritage_nerf.export.mobilenerf import VIEWERS
from heritage_nerf.models.views import Camera, camera_ray_batch
from heritage_nerf.render.asset import Asset, load_mlp, parse_obj
from heritage_nerf.render.raster import cast
from heritage_nerf.render.reference import colour_mlp, texel_index


def load_export(folder) -> tuple[Asset, dict]:
    """The exported folder as an :class:`Asset` (triangles in OBJ coordinates, raw texel bytes,
    the folded MLP) and its ``export.json``."""
    from PIL import Image

    root = Path(folder)
    info = json.loads((root / "export.json").read_text())
    mlp = json.loads((root / "mlp.json").read_text())
    tris, uvs, pages, tex, starts, sizes, start = [], [], [], [], [], [], 0
    for i in range(int(mlp["obj_num"])):
        v, vt, faces = parse_obj((root / f"shape{i}.obj").read_bytes(), f"shape{i}.obj")
        tris.append(torch.from_numpy(v[faces[..., 0]]).float())
        uvs.append(torch.from_numpy(vt[faces[..., 1]]).float())
        pages.append(torch.full((faces.shape[0],), i, dtype=torch.long))
        f0 = np.asarray(Image.open(root / f"shape{i}.pngfeat0.png").convert("RGBA"))
        f1 = np.asarray(Image.open(root / f"shape{i}.pngfeat1.png").convert("RGBA"))
        tex.append(torch.from_numpy(np.concatenate([f0, f1], -1).reshape(-1, 8)))
        starts.append(start)
        sizes.append((f0.shape[1], f0.shape[0]))
        start += f0.shape[0] * f0.shape[1]
    asset = Asset(root=root, manifest=info, triangles=torch.cat(tris), uvs=torch.cat(uvs),
                  page=torch.cat(pages), texels=torch.cat(tex), page_start=torch.tensor(starts),
                  page_size=torch.tensor(sizes).reshape(-1, 2), layers=load_mlp(mlp),
                  background=torch.ones(3), supersample=2)
    return asset, info


def export_camera(camera: Camera, world_to_export) -> Camera:
    """``camera`` (world) as seen in export coordinates: the similarity maps its centre, its
    rotation turns the axes (the uniform scale leaves angles, so the intrinsics stay)."""
    m = torch.as_tensor(np.asarray(world_to_export), dtype=torch.float64)
    scale = torch.linalg.det(m[:3, :3]).abs() ** (1 / 3)
    c2w = camera.c2w.double().clone()
    c2w[:3, :3] = (m[:3, :3] / scale) @ c2w[:3, :3]
    c2w[:3, 3] = m[:3, :3] @ camera.c2w[:3, 3].double() + m[:3, 3]
    return Camera(c2w.float(), camera.intrinsics, camera.width, camera.height, camera.distortion)


@torch.no_grad()
def render_mobilenerf(export: Asset, info: dict, camera: Camera) -> dict:
    """What the MobileNeRF viewer named in ``info["viewer"]`` shows from ``camera`` (export
    coordinates, see :func:`export_camera`), at 2 x 2 sub-samples per pixel.

    Returns: ``{"rgb" [H, W, 3], "acc" [H, W] coverage n/4}``, float32 on the CPU.
    """
    dev = export.device
    swizzle = torch.tensor(VIEWERS[info["viewer"]].swizzle, dtype=torch.float32, device=dev)
    o, d = camera_ray_batch(camera, dev, 2)

    def accept(tri, b1, b2):
        return export.texels[texel_index(export, tri, b1, b2), 0] > 0

    tri, _, b1, b2 = cast(export.triangles, camera.c2w, o, d, (camera.width, camera.height), accept)
    covered = tri >= 0
    g_feat = torch.zeros(o.shape[0], 8, device=dev)  # the cleared G-buffer: rgb 0 ...
    g_feat[:, [3, 7]] = 0.5  # ... alpha 0.5
    g_dir = torch.zeros(o.shape[0], 4, device=dev)
    g_dir[:, 3] = 0.5
    idx = covered.nonzero()[:, 0]
    if idx.numel():
        g_feat[idx] = export.texels[texel_index(export, tri[idx], b1[idx], b2[idx])].float() / 255.0
        g_dir[idx] = torch.cat([d[idx] / d[idx].norm(dim=-1, keepdim=True), torch.ones_like(d[idx, :1])], -1)
    # bilinear fetch at the pixel centre of a 2x target = the mean of the 4 sub-samples
    feat = g_feat.reshape(-1, 4, 8).mean(1)
    dirs = g_dir.reshape(-1, 4, 4).mean(1)
    feat[:, [3, 7]] = 2 * feat[:, [3, 7]] - 1
    cov = 2 * dirs[:, 3] - 1
    drawn = dirs[:, 3] >= 0.6
    rgb = torch.ones(feat.shape[0], 3, device=dev)
    if bool(drawn.any()):
        x = torch.cat([feat[drawn], dirs[drawn, :3] @ swizzle.T], -1)
        c = cov[drawn, None]
        rgb[drawn] = c * colour_mlp(export.layers, x) + (1 - c)
    h, w = camera.height, camera.width
    return {"rgb": rgb.reshape(h, w, 3).cpu(), "acc": torch.where(drawn, cov, 0 * cov).reshape(h, w).cpu()}
