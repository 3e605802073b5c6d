"""``manifest.json``: the one description of a baked asset that the viewer and the tools read.

The full contract (every key, units, the UV and texture conventions) is docs/asset-format.md;
this module builds the dictionary and checks one on load. Bump :data:`VERSION` on any change a
reader of the previous version would misread.
"""

from __future__ import annotations

import json
from pathlib import Path

FORMAT = "heritage-nerf-asset"
VERSION = 2
READS = (1, 2)
"""Versions this hnerf reads: 1 had an OBJ per page (``"obj"``), 2 a binary mesh (``"mesh"``,
``"vertices"``: bake/mesh)."""
MANIFEST = "manifest.json"
MLP_FILE = "mlp.json"
VIEW_DIR = "world, unit, from camera to point"

# how the viewer must load and sample the feature textures
TEXTURE_RULES = {
    "filter": "nearest", "mipmaps": False, "flip_y": True, "premultiply_alpha": False,
    "color_space": "none", "occupied": "feat0.r > 0",
}
TEXEL_FILTERS = {
    "nearest": "the texel (floor(u*W), floor((1-v)*H)) alone",
    "bilinear": ("the four texel centres around (u*W - 0.5, (1-v)*H - 0.5), clamped to the nearest texel's "
                 "patch, weighted bilinearly where occupied (feat0.r > 0) and 0 where empty, renormalised; "
                 "a fragment is kept or discarded by the nearest texel"),
}
"""How a fragment reads its features, ``texture.filter`` (docs/asset-format.md, "Texel filter");
a manifest without one is ``nearest``."""
UV_RULE = ("u = (x0 + 0.5 + s*(P-1)) / W, v = 1 - (y0 + 0.5 + t*(P-1)) / H; texel = "
           "(floor(u*W), floor((1-v)*H)) from the top-left of the PNG")


class AssetError(ValueError):
    """A directory is not a readable baked asset; the message says why."""


def page_files(i: int) -> dict:
    """The published file names of page ``i``."""
    return {"mesh": f"shape{i}.mesh.bin", "feat0": f"shape{i}.pngfeat0.png", "feat1": f"shape{i}.pngfeat1.png"}


def geometry_file(page: dict) -> str:
    """The page's geometry file: its binary mesh (format 2) or its OBJ (format 1)."""
    return page["mesh"] if "mesh" in page else page["obj"]


def page_file_names(page: dict) -> list[str]:
    """Every file of one manifest page, geometry first."""
    return [geometry_file(page), page["feat0"], page["feat1"]]


def build_manifest(*, pages: list[dict], grid: int, scene_box, centre, half: float, patch: int,
                   mlp: dict, background, supersample: int, counts: dict, source: dict,
                   sizes: dict, space: dict | None = None, scale: dict | None = None,
                   evidence: dict | None = None, texel_filter: str = "nearest") -> dict:
    """Assemble the manifest (see docs/asset-format.md for each key).

    ``pages``: ``[{"mesh", "feat0", "feat1", "quads", "vertices", "width", "height"}]``; ``sizes``:
    ``{file name: bytes}`` of every file but the manifest itself; ``texel_filter``: one of
    :data:`TEXEL_FILTERS`, the one the model was trained to be read with.
    """
    if texel_filter not in TEXEL_FILTERS:
        raise ValueError(f"texel_filter must be one of {', '.join(TEXEL_FILTERS)}, got {texel_filter!r}")
    return {
        "format": FORMAT,
        "version": VERSION,
        "pages": pages,
        "grid": int(grid),
        "scene_box": [[float(x) for x in row] for row in scene_box],
        "cube": {"centre": [float(x) for x in centre], "half": float(half)},
        "patch": int(patch),
        "triangles": "per quad: T0 = (V00, V10, V11), T1 = (V00, V11, V01); two-sided",
        "uv": UV_RULE,
        "texture": {**TEXTURE_RULES, "filter": texel_filter, "filter_rule": TEXEL_FILTERS[texel_filter]},
        "mlp": mlp,
        "view_dir": VIEW_DIR,
        "background": [float(x) for x in background],
        "supersample": int(supersample),
        "counts": counts,
        "source": source,
        **({"space": space} if space is not None else {}),
        # metres per unit and how it was set (measure/scale.py); "none" when unscaled
        "scale": scale if scale is not None else {"metres_per_unit": None, "method": "none", "residual": None,
                                                  "note": "no scale set: lengths are in scene units"},
        **({"evidence": evidence} if evidence is not None else {}),
        "bytes": dict(sizes),
        "total_mb": round(sum(sizes.values()) / 1e6, 3),
    }


def texel_filter(d: dict) -> str:
    """The texel filter of manifest ``d`` (``nearest`` for one that names none)."""
    tex = d.get("texture")
    return tex.get("filter", "nearest") if isinstance(tex, dict) else "nearest"


def read_manifest(root) -> dict:
    """The checked manifest of the asset directory ``root``; :class:`AssetError` says what is
    wrong (no manifest, not JSON, another format or version)."""
    mpath = Path(root) / MANIFEST
    if not mpath.is_file():
        raise AssetError(f"{root} is not a baked asset (no {MANIFEST}); make one with hnerf bake")
    try:
        return check_manifest(json.loads(mpath.read_text()), str(mpath))
    except json.JSONDecodeError as e:
        raise AssetError(f"{mpath} is not valid JSON ({e})") from None


def check_manifest(d: dict, where: str = "manifest.json") -> dict:
    """Raise :class:`AssetError` unless ``d`` is a manifest this version reads; returns ``d``."""
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise AssetError(f"{where} is not a {FORMAT} manifest")
    if d.get("version") not in READS:
        raise AssetError(f"{where} has format version {d.get('version')}; this hnerf reads versions "
                         f"{', '.join(map(str, READS))} (a newer hnerf made it: update hnerf, or bake again)")
    missing = [k for k in ("pages", "grid", "patch", "mlp", "background", "supersample") if k not in d]
    if missing:
        raise AssetError(f"{where} lacks {', '.join(missing)}")
    filt = texel_filter(d)
    if filt not in TEXEL_FILTERS:
        raise AssetError(f"{where}: texture filter {filt!r} is not one this hnerf reads "
                         f"({', '.join(TEXEL_FILTERS)}); update hnerf, or bake again")
    for i, p in enumerate(d["pages"]):
        keys = ("obj",) if d["version"] == 1 else ("mesh", "vertices")
        for k in (*keys, "feat0", "feat1", "quads", "width", "height"):
            if not isinstance(p, dict) or k not in p:
                raise AssetError(f"{where}: page {i} lacks {k!r}")
    return d
