"""The evidence report of a baked asset: how much of it the photos saw well, and the weakly
seen regions to photograph on a second visit, each with a camera to fly to and a thumbnail."""

from __future__ import annotations

import json

import numpy as np
import torch

from heritage_nerf.files import png_bytes, to_uint8
from heritage_nerf.measure.evidence import BANDS, read_evidence, weak_regions
from heritage_nerf.models.views import Camera

THUMB_WIDTH = 240
WEAK_TINT = (1.0, 0.15, 0.1)
"""Thumbnails tint the quads with at most ``max_views`` photos this colour (half strength)."""


def evidence_report(asset, train_cameras: list[Camera], max_views: int = 1) -> tuple[dict, dict[str, bytes]]:
    """``(report, files)`` for a loaded asset and its training cameras.

    ``report``: ``{"quads", "bands": [{"band", "quads", "share"}], "weak_share", "regions":
    [{"centre", "quads", "views", "camera": {"position", "look_at", "fov_y"}, "thumbnail"}],
    "max_views", "scale"}``; ``files``: ``{thumbnail name: PNG bytes}``. Raises
    ``EvidenceError`` for an asset without an evidence map.
    """
    ev = read_evidence(asset)
    n = len(ev.views)
    bands = []
    for lo, hi in BANDS:
        m = int(((ev.views >= lo) & (ev.views <= hi)).sum())
        bands.append({"band": f"{lo}-{hi}" if hi < 10 ** 9 else f"{lo}+", "quads": m,
                      "share": round(m / n, 4) if n else 0.0})
    cube = asset.manifest["cube"]
    centres = np.stack([c.c2w[:3, 3].double().numpy() for c in train_cameras]) if train_cameras else np.zeros((0, 3))
    regions = weak_regions(ev, centres, max_views=max_views, box=(cube["centre"], cube["half"])) if len(centres) else []
    files, out = {}, []
    tmpl = train_cameras[0] if train_cameras else None
    for i, r in enumerate(regions):
        entry = {"centre": r.centre, "quads": r.quads, "views": round(r.views, 2), "camera": dict(r.camera)}
        if tmpl is not None:
            cam = _thumb_camera(tmpl, r.camera["position"], r.centre)
            entry["camera"]["fov_y"] = float(np.degrees(2 * np.arctan(0.5 * cam.height / float(cam.intrinsics[1]))))
            name = f"evidence_region_{i}.png"
            files[name] = png_bytes(to_uint8(_thumbnail(asset, cam, ev.views <= max_views)))
            entry["thumbnail"] = name
        out.append(entry)
    report = {"quads": n, "bands": bands, "max_views": max_views,
              "weak_share": round(float((ev.views <= max_views).mean()), 4) if n else 0.0,
              "regions": out, "scale": asset.manifest.get("scale")}
    return report, files


def _thumb_camera(tmpl: Camera, eye, target) -> Camera:
    """The template's intrinsics at :data:`THUMB_WIDTH` px, at ``eye`` looking at ``target``."""
    from heritage_nerf.bake.sampling import look_at

    f = THUMB_WIDTH / tmpl.width
    cam = tmpl.scaled(f)
    c2w = look_at(torch.tensor(eye, dtype=torch.float32), torch.tensor(target, dtype=torch.float32))
    return Camera(c2w, cam.intrinsics, cam.width, cam.height, None)


def _thumbnail(asset, cam: Camera, weak: np.ndarray) -> torch.Tensor:
    """``[H, W, 3]`` render with the weakly seen quads tinted."""
    from heritage_nerf.render import render_asset

    r = render_asset(asset, cam, quads=True)
    q = r["quad"]
    hit_weak = torch.zeros(q.shape, dtype=torch.bool)
    ok = q >= 0
    hit_weak[ok] = torch.from_numpy(weak)[q[ok]]
    share = hit_weak.float().mean(-1, keepdim=True)  # of the pixel's sub-samples
    tint = torch.tensor(WEAK_TINT)
    return (r["rgb"] * (1 - 0.5 * share) + 0.5 * share * tint).clamp(0, 1)


def report_json(report: dict) -> bytes:
    return (json.dumps(report, indent=1) + "\n").encode()
