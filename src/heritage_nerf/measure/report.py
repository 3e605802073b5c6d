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


def evidence_report(asset, train_cameras: list[Camera], max_views: int = 1, names: list[str] | None = None,
                    min_quads: int = 20) -> tuple[dict, dict[str, bytes]]:
    """``(report, files)`` for a loaded asset and its training cameras.

    ``report``: ``{"quads", "bands": [{"band", "quads", "share"}], "weak_share", "regions":
    [{"centre", "quads", "views", "camera": {"position", "look_at", "fov_y"}, "thumbnail", "photo",
    "advice"}], "max_views", "scale"}``; ``files``: ``{thumbnail name: PNG bytes}``. ``names``: what
    to call each training camera's photo (the nearest one is named in the region's advice);
    ``min_quads``: smaller clusters are dropped (:func:`weak_regions`). Each region's camera is
    the one of its candidates -- from the three nearest training cameras' positions, looking at
    the region -- that sees most of its quads. Raises ``EvidenceError`` for an asset without an
    evidence map.
    """
    ev = read_evidence(asset)
    # the sky's quads are no surface a photo measured (evidence 0): shares are of the scene's quads
    views = ev.views[ev.measured()]
    n = len(views)
    bands = []
    for lo, hi in BANDS:
        m = int(((views >= lo) & (views <= hi)).sum())
        bands.append({"band": f"{lo}-{hi}" if hi < 10 ** 9 else f"{lo}+", "quads": m,
                      "share": round(m / n, 4) if n else 0.0})
    cube = asset.manifest["cube"]
    centres = np.stack([c.c2w[:3, 3].double().numpy() for c in train_cameras]) if train_cameras else np.zeros((0, 3))
    regions = weak_regions(ev, centres, max_views=max_views, box=(cube["centre"], cube["half"]),
                           min_quads=min_quads) if len(centres) else []
    weak = ev.weak(max_views)
    files, out = {}, []
    tmpl = train_cameras[0] if train_cameras else None
    for i, r in enumerate(regions):
        photo = names[r.nearest] if names and 0 <= r.nearest < len(names) else f"photo {r.nearest + 1}"
        entry = {"centre": r.centre, "quads": r.quads, "views": round(r.views, 2), "camera": dict(r.camera),
                 "photo": photo, "advice": f"Take more photos from here: near {photo}, facing this part, "
                                           "from a few steps to either side."}
        if tmpl is not None:
            cam, eye = _seeing_camera(asset, tmpl, centres, r)
            entry["camera"]["position"] = [float(x) for x in eye]
            entry["camera"]["fov_y"] = float(np.degrees(2 * np.arctan(0.5 * cam.height / float(cam.intrinsics[1]))))
            name = f"evidence_region_{i}.png"
            files[name] = png_bytes(to_uint8(_thumbnail(asset, cam, weak)))
            entry["thumbnail"] = name
        out.append(entry)
    report = {"quads": n, "bands": bands, "max_views": max_views,
              "weak_share": round(float(weak.sum()) / n, 4) if n else 0.0,
              "regions": out, "scale": asset.manifest.get("scale")}
    return report, files


def _seeing_camera(asset, tmpl: Camera, centres: np.ndarray, region) -> tuple[Camera, np.ndarray]:
    """``(thumbnail camera, eye)``: of the three training positions nearest the region, the one
    looking at it that sees most of its quads (a small render each: the nearest may be occluded)."""
    from heritage_nerf.render import render_asset

    order = np.argsort(np.linalg.norm(centres - np.asarray(region.centre), axis=1))[:3]
    members = torch.from_numpy(np.asarray(region.members if region.members is not None else [], np.int64))
    best, best_seen = None, -1
    for k in order:
        cam = _thumb_camera(tmpl, centres[k], region.centre)
        q = render_asset(asset, cam.scaled(0.25), supersample=1, quads=True)["quad"].reshape(-1)
        seen = int(torch.isin(q[q >= 0], members).sum()) if len(members) else 0
        if seen > best_seen:
            best, best_seen = (cam, centres[k]), seen
    return best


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

    r = render_asset(asset, cam, supersample=1, quads=True)  # one sample a pixel: a thumbnail, and bakes wait for it
    q = r["quad"]
    hit_weak = torch.zeros(q.shape, dtype=torch.bool)
    ok = q >= 0
    hit_weak[ok] = torch.from_numpy(weak)[q[ok]]
    share = hit_weak.float().mean(-1, keepdim=True)  # of the pixel's sub-samples
    tint = torch.tensor(WEAK_TINT)
    return (r["rgb"] * (1 - 0.5 * share) + 0.5 * share * tint).clamp(0, 1)


def report_json(report: dict) -> bytes:
    return (json.dumps(report, indent=1) + "\n").encode()
