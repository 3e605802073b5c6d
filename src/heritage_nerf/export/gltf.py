"""A glTF 2.0 binary (``.glb``) of a baked asset: the kept quads as a standard mesh with a baked
colour texture, for Blender, three.js' GLTFLoader and model viewers (docs/export.md).

- **Geometry**: one primitive per atlas page, 4 vertices and 2 triangles per quad, exactly the
  OBJ's (the same corners, UVs and diagonal). Positions are the world's turned to glTF's +y up
  (:func:`heritage_nerf.export.mobilenerf.up_rotation`; for our z-up scenes ``(x, z, -y)``,
  which Blender's importer turns back), not moved; in **metres** when the asset has a metric
  scale (``manifest.scale``, measure/scale: glTF's unit is the metre, so a tool measures true
  lengths), else in scene units. ``asset.extras.export.world_to_gltf`` holds the 4 x 4
  (row-major) matrix, scale included, and ``asset.extras.export.scale`` the asset's scale.
- **Colour**: a view-independent colour per texel, the colour MLP on the texel's 8 features
  *averaged over* :data:`DIRECTIONS` view directions spread evenly over the sphere
  (a Fibonacci lattice). A glTF texture cannot depend on the view; the mean over all directions
  is the least-squares best constant for a viewer moving all around the object, where any one
  direction would favour one side (and, for a direction no training camera looked along, show
  the MLP's extrapolation). The price is the view-dependent part (highlights): gone.
- **Material**: ``KHR_materials_unlit`` (the colour is the captured radiance, lighting included;
  tools that ignore the extension fall back to a rough, non-metal PBR material), double-sided
  (quads have no front), ``alphaMode MASK`` with alpha 0 on empty texels (the viewer's discard)
  and NEAREST sampling (one texel is one trained sample; LINEAR in a tool that overrides it stays
  inside each patch, whose corner UVs are texel centres).
- **Metadata**: ``asset.extras.heritage`` is the metadata given; ``asset.extras.export`` says how
  the file was made. ``asset.copyright`` is ``metadata["copyright"]`` when given.

The texture holds sRGB-encoded 8-bit values, as glTF's baseColorTexture must: the MLP's output is
what our viewer writes to the screen unchanged, i.e. already display (sRGB) values.
"""

from __future__ import annotations

import io
import json
import math
import struct

import numpy as np
import torch

from heritage_nerf.export.mobilenerf import up_rotation
from heritage_nerf.export.source import ExportError, read_asset

#: View directions the colour MLP is averaged over per texel.
DIRECTIONS = 32
_FLOAT, _UINT = 5126, 5125  # glTF componentType
_ARRAY, _ELEMENTS = 34962, 34963  # bufferView target
_NEAREST, _CLAMP = 9728, 33071


def sphere_directions(n: int = DIRECTIONS) -> torch.Tensor:
    """``[n, 3]`` unit vectors evenly spread over the sphere (Fibonacci lattice)."""
    i = torch.arange(n, dtype=torch.float64) + 0.5
    z = 1 - 2 * i / n
    r = torch.sqrt(1 - z * z)
    phi = math.pi * (3 - math.sqrt(5)) * i
    return torch.stack([r * torch.cos(phi), r * torch.sin(phi), z], -1).float()


@torch.no_grad()
def diffuse_colours(layers: list, texels: torch.Tensor, directions: torch.Tensor,
                    chunk: int = 1 << 14) -> torch.Tensor:
    """Mean colour of the colour MLP over ``directions`` for each texel.

    Args: ``layers`` ``[(W [in, out], b [out])]`` (render/asset ``load_mlp``), ``texels [M, 8]``
        uint8 features, ``directions [D, 3]`` unit.
    Returns: ``[M, 3]`` float32 in [0, 1]: ``mean_d sigmoid(MLP([texels / 255, d]))``.
    """
    from heritage_nerf.render.reference import colour_mlp

    out = torch.empty(texels.shape[0], 3)
    n_dir = directions.shape[0]
    for a in range(0, texels.shape[0], chunk):
        f = texels[a:a + chunk].float() / 255.0
        x = torch.cat([f[:, None].expand(-1, n_dir, 8), directions[None].expand(f.shape[0], -1, 3)], -1)
        out[a:a + chunk] = colour_mlp(layers, x.reshape(-1, 11)).reshape(-1, n_dir, 3).mean(1)
    return out


def _png(rgba: np.ndarray) -> bytes:
    from heritage_nerf.files import png_bytes

    return png_bytes(rgba)


def _page_texture(layers, f0: np.ndarray, f1: np.ndarray, directions) -> bytes:
    """RGBA PNG of one page: the diffuse colour on occupied texels (alpha 255), 0 elsewhere."""
    occ = f0[..., 0] > 0
    feats = torch.from_numpy(np.concatenate([f0, f1], -1)[occ])
    out = np.zeros(f0.shape, np.uint8)
    if feats.shape[0]:
        rgb = diffuse_colours(layers, feats, directions)
        out[occ, :3] = np.clip(np.round(rgb.numpy() * 255), 0, 255).astype(np.uint8)
        out[occ, 3] = 255
    return _png(out)


def _rgba(b: bytes) -> np.ndarray:
    from PIL import Image

    with Image.open(io.BytesIO(b)) as im:
        if im.mode != "RGBA":
            raise ExportError(f"feature PNG in mode {im.mode}, expected RGBA (bake the asset again)")
        return np.asarray(im)


class _Bin:
    """The GLB's binary chunk: appended views, each 4-byte aligned."""

    def __init__(self):
        self.data = bytearray()
        self.views: list[dict] = []

    def add(self, blob: bytes, target: int | None = None) -> int:
        self.data += b"\0" * (-len(self.data) % 4)
        view = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(blob)}
        if target is not None:
            view["target"] = target
        self.data += blob
        self.views.append(view)
        return len(self.views) - 1


def glb_bytes(asset_dir, metadata: dict | None = None, up=(0.0, 0.0, 1.0),
              directions: int = DIRECTIONS) -> bytes:
    """The ``.glb`` of the asset in ``asset_dir`` (see the module docstring for the conventions).

    Args:
        asset_dir: a directory written by ``hnerf bake``.
        metadata: JSON object stored as ``asset.extras.heritage``.
        up: the world's up direction, turned into glTF's +y.
        directions: view directions the colour MLP is averaged over per texel.
    Returns: the GLB file's bytes. Raises :class:`ExportError` for an unreadable asset.
    """
    from heritage_nerf import __version__
    from heritage_nerf.bake.manifest import geometry_file
    from heritage_nerf.render.asset import TRIANGLE_CORNERS, AssetError, load_mlp, page_quads

    if metadata is not None and not isinstance(metadata, dict):
        raise ExportError("metadata must be a JSON object (a dict)")
    asset = read_asset(asset_dir)
    man = asset.manifest
    try:
        layers = load_mlp(json.loads(asset.files[asset.mlp_name]), man["mlp"])
    except (AssetError, ValueError) as e:
        raise ExportError(f"{asset.root}: {e}") from None
    rot = up_rotation(up)
    scale = man.get("scale") or {"metres_per_unit": None, "method": "none", "residual": None}
    mpu = scale.get("metres_per_unit")
    if mpu is not None and not (isinstance(mpu, (int, float)) and math.isfinite(mpu) and mpu > 0):
        raise ExportError(f"{asset.root}: manifest scale.metres_per_unit is {mpu!r}; re-set it with hnerf scale")
    rot = rot * (float(mpu) if mpu is not None else 1.0)  # a similarity: positions in metres when scaled
    dirs = sphere_directions(int(directions))
    buf = _Bin()
    doc = {"accessors": [], "images": [], "textures": [], "materials": [], "samplers": [
        {"magFilter": _NEAREST, "minFilter": _NEAREST, "wrapS": _CLAMP, "wrapT": _CLAMP}]}
    prims = []
    # The sky's pages close every ray of a viewer inside the scene; a glTF viewer frames the
    # model from outside, where that cube would hide it (docs/asset-format.md, "The sky").
    pages = [p for p in man["pages"] if not p.get("sky")]
    for i, p in enumerate(pages):
        try:
            corners, corner_uv = page_quads(p, man["patch"], asset.files[geometry_file(p)])
        except AssetError as e:
            raise ExportError(str(e)) from None
        # one glTF vertex per quad corner (each quad owns its 4 UVs)
        positions = (corners.reshape(-1, 3) @ rot.T).astype(np.float32).reshape(-1, 3)
        vt = corner_uv.reshape(-1, 2)
        uvs = np.stack([vt[:, 0], 1 - vt[:, 1]], -1).astype(np.float32)  # glTF: v runs down the image
        index = (4 * np.arange(len(corners))[:, None, None] + TRIANGLE_CORNERS).astype(np.uint32).reshape(-1)
        acc = doc["accessors"]
        acc.append({"bufferView": buf.add(positions.tobytes(), _ARRAY), "componentType": _FLOAT,
                    "count": len(positions), "type": "VEC3",
                    "min": positions.min(0).tolist(), "max": positions.max(0).tolist()})
        acc.append({"bufferView": buf.add(uvs.tobytes(), _ARRAY), "componentType": _FLOAT,
                    "count": len(uvs), "type": "VEC2"})
        acc.append({"bufferView": buf.add(index.tobytes(), _ELEMENTS), "componentType": _UINT,
                    "count": len(index), "type": "SCALAR"})
        png = _page_texture(layers, _rgba(asset.files[p["feat0"]]), _rgba(asset.files[p["feat1"]]), dirs)
        doc["images"].append({"bufferView": buf.add(png), "mimeType": "image/png", "name": f"colour{i}"})
        doc["textures"].append({"source": i, "sampler": 0})
        doc["materials"].append({
            "name": f"page{i}", "doubleSided": True, "alphaMode": "MASK", "alphaCutoff": 0.5,
            "pbrMetallicRoughness": {"baseColorTexture": {"index": i}, "metallicFactor": 0.0,
                                     "roughnessFactor": 1.0},
            "extensions": {"KHR_materials_unlit": {}}})
        prims.append({"attributes": {"POSITION": 3 * i, "TEXCOORD_0": 3 * i + 1}, "indices": 3 * i + 2,
                      "material": i, "mode": 4})
    world_to_gltf = np.eye(4)
    world_to_gltf[:3, :3] = rot
    meta = dict(metadata or {})
    asset_info = {"version": "2.0", "generator": f"heritage-nerf {__version__} (hnerf export --format glb)",
                  "extras": {"heritage": meta, "export": {
                      "world_to_gltf": world_to_gltf.tolist(),
                      "units": "metres" if mpu is not None else "scene units (unscaled)", "scale": scale,
                      "colour": f"mean of the colour MLP over {int(directions)} view directions (Fibonacci sphere)",
                      "quads": sum(int(p["quads"]) for p in pages),
                      "sky_quads_left_out": sum(int(p["quads"]) for p in man["pages"] if p.get("sky")),
                      "source_counts": man.get("counts", {}), "background": man.get("background")}}}
    if isinstance(meta.get("copyright"), str):
        asset_info["copyright"] = meta["copyright"]
    doc = {"asset": asset_info, "extensionsUsed": ["KHR_materials_unlit"], "scene": 0,
           "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "name": str(meta.get("title") or "model")}],
           "meshes": [{"primitives": prims}], **doc, "bufferViews": buf.views,
           "buffers": [{"byteLength": len(buf.data)}]}
    try:
        js = json.dumps(doc, ensure_ascii=False, allow_nan=False).encode()
    except (TypeError, ValueError) as e:
        raise ExportError(f"metadata is not JSON-serialisable ({e})") from None
    js += b" " * (-len(js) % 4)
    bin_ = bytes(buf.data) + b"\0" * (-len(buf.data) % 4)
    total = 12 + 8 + len(js) + 8 + len(bin_)
    return (struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<I4s", len(js), b"JSON") + js
            + struct.pack("<I4s", len(bin_), b"BIN\0") + bin_)
