"""The weakly seen regions of a baked asset as a file beside it (``weak_regions.json`` and a
thumbnail per region), grouped once, here (:func:`..evidence.weak_regions`): the viewer's
"Weakly seen regions" list, the project page and the capture report all read this file.

::

    {"format": "heritage-nerf-weak-regions", "version": 1,
     "asset": {"bytes": {file: size, ...}, "quads": Q},   # the manifest's: whose regions these are
     "max_views": 1, "quads": Q, "weak_share": 0.12, "count": N,
     "regions": [{"centre": [3], "quads", "views", "camera": {"position", "look_at", "fov_y"},
                  "thumbnail": "evidence_region_0.png", "photo": "IMG_0003.JPG", "advice": "Take more photos from here: ..."}]}

A list whose ``asset`` is not the asset's own (another bake's, copied over) is refused by
:func:`check_region_list`, and by the viewer, with what to do.
"""

from __future__ import annotations

import json

from heritage_nerf.measure.evidence import EvidenceError

WEAK_REGIONS = "weak_regions.json"
FORMAT = "heritage-nerf-weak-regions"


def asset_key(manifest: dict) -> dict:
    """What ties a region list to its asset: the manifest's file sizes and its quad count."""
    return {"bytes": dict(manifest.get("bytes") or {}), "quads": int(sum(int(p["quads"]) for p in manifest["pages"]))}


def region_files(asset, train_cameras, names: list[str] | None = None, max_views: int = 1,
                 min_quads: int = 20) -> dict[str, bytes]:
    """``{"weak_regions.json": ..., "evidence_region_i.png": ...}`` of a loaded asset
    (:func:`..report.evidence_report`: quads seen by at most ``max_views`` training photos, in
    clusters of ``min_quads`` or more); nothing is written here. Raises ``EvidenceError`` for an
    asset without an evidence map."""
    from heritage_nerf.measure.report import evidence_report

    report, thumbs = evidence_report(asset, train_cameras, max_views=max_views, names=names, min_quads=min_quads)
    doc = {"format": FORMAT, "version": 1, "asset": asset_key(asset.manifest), "max_views": max_views,
           "quads": report["quads"], "weak_share": report["weak_share"], "count": len(report["regions"]),
           "regions": report["regions"]}
    return {WEAK_REGIONS: (json.dumps(doc, indent=1) + "\n").encode(), **thumbs}


def check_region_list(doc, manifest: dict, where: str = WEAK_REGIONS) -> dict:
    """``doc`` (a parsed region list) if it is this asset's; raises ``EvidenceError`` saying what to do."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise EvidenceError(f"{where} is not a {FORMAT} file: bake the asset again to write it")
    if doc.get("version") != 1:
        raise EvidenceError(f"{where} is version {doc.get('version')!r}; this hnerf reads version 1: bake again")
    if doc.get("asset") != asset_key(manifest):
        raise EvidenceError(f"{where} belongs to another asset (its file sizes or quad count differ from "
                            "manifest.json's): it was copied from another bake. Bake this asset again to list its own regions")
    if not isinstance(doc.get("regions"), list):
        raise EvidenceError(f"{where} has no regions list: bake the asset again")
    return doc


def write_weak_regions(asset_dir, scene_dir, downscale: int = 1, labels: dict | None = None) -> dict:
    """Compute and write the region list and thumbnails beside the asset in ``asset_dir`` from the
    training cameras of ``scene_dir`` (``labels``: ``{image name: upload name}``, for the advice),
    the thumbnails first and the list last (it names them), each atomically; the list is checked
    against the asset first, so a wrong one is never written. Returns the list. Raises
    ``EvidenceError`` (no evidence map) or the scene's errors (``SceneError``, ``OSError``)."""
    from pathlib import Path

    from heritage_nerf.data import load_scene
    from heritage_nerf.files import write_atomic
    from heritage_nerf.models.views import scene_camera
    from heritage_nerf.render import load_asset

    asset_dir = Path(asset_dir)
    scene = load_scene(scene_dir, "train", int(downscale))
    cams = [scene_camera(scene, i) for i in range(scene.num_images)]
    names = [str((labels or {}).get(n, n)) for n in scene.names]
    asset = load_asset(asset_dir)
    files = region_files(asset, cams, names)
    doc = check_region_list(json.loads(files[WEAK_REGIONS]), asset.manifest)
    for name in sorted(files, key=lambda n: n == WEAK_REGIONS):
        write_atomic(asset_dir / name, files[name])
    return doc
