"""Load a baked asset (manifest + mesh pages + feature PNGs + mlp.json) into tensors.

The loader reads what the viewer reads, by the rules of docs/asset-format.md, and nothing the
baker knows besides: triangles come from each page's binary mesh (format 2: corner positions,
UVs from the manifest's atlas rule) or OBJ (format 1: any ``f v/vt ...`` triangle list, UVs from
``vt``), features from the two PNGs of each page, the network from ``mlp.json``.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from heritage_nerf.bake.atlas import Page, corner_uvs
from heritage_nerf.bake.manifest import AssetError, geometry_file, page_file_names, read_manifest, texel_filter
from heritage_nerf.bake.mesh import parse_mesh

_V = re.compile(rb"^v[ \t]+(\S+)[ \t]+(\S+)[ \t]+(\S+)", re.M)
_VT = re.compile(rb"^vt[ \t]+(\S+)[ \t]+(\S+)", re.M)
_CORNER = rb"[ \t]+(\d+)/(\d+)(?:/\d*)?"
_F = re.compile(rb"^f" + _CORNER * 3 + rb"[ \t]*\r?$", re.M)
_ANY_F = re.compile(rb"^f[ \t]", re.M)


@dataclass
class Asset:
    """A baked asset in memory.

    Attributes:
        root: its directory.
        manifest: the parsed ``manifest.json``.
        triangles: ``[T, 3, 3]`` float32 world positions of every triangle's vertices.
        uvs: ``[T, 3, 2]`` float32 texture coordinates of those vertices.
        page: ``[T]`` int64 page of each triangle.
        texels: ``[sum_i H_i W_i, 8]`` uint8 features of every page's texels (feat0 RGBA then
            feat1 RGBA), page ``i`` starting at ``page_start[i]``, row-major from the PNG's top row.
        page_start: ``[pages]`` int64; page_size: ``[pages, 2]`` int64 ``(W, H)``.
        layers: colour MLP as ``[(W [in, out], b [out])]`` float32 (``y = x W + b``).
        background: ``[3]`` float32.
        supersample: sub-samples per pixel side the asset is meant to be viewed with.
    """

    root: Path
    manifest: dict
    triangles: torch.Tensor
    uvs: torch.Tensor
    page: torch.Tensor
    texels: torch.Tensor
    page_start: torch.Tensor
    page_size: torch.Tensor
    layers: list
    background: torch.Tensor
    supersample: int

    @property
    def texel_filter(self) -> str:
        """How fragments read their texels: ``nearest`` or ``bilinear`` (bake/manifest.TEXEL_FILTERS)."""
        return texel_filter(self.manifest)

    @property
    def patch(self) -> int:
        """Texels per side of a quad's patch."""
        return int(self.manifest["patch"])

    def to(self, device) -> "Asset":
        """A copy with every tensor on ``device``."""
        mv = lambda x: x.to(device)  # noqa: E731
        return replace(self, triangles=mv(self.triangles), uvs=mv(self.uvs), page=mv(self.page),
                       texels=mv(self.texels), page_start=mv(self.page_start), page_size=mv(self.page_size),
                       layers=[(mv(w), mv(b)) for w, b in self.layers], background=mv(self.background))

    @property
    def device(self) -> torch.device:
        return self.triangles.device


def parse_obj(data: bytes, where: str = "OBJ") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, UVs and triangles of an OBJ.

    Returns: ``(v [V, 3] float64, vt [U, 2] float64, faces [T, 3, 2] int64)`` with 0-based
    ``(position, uv)`` index pairs. Only triangles with ``v/vt`` (or ``v/vt/vn``) corners are
    accepted (:class:`AssetError` otherwise).
    """
    try:
        v = np.array(_V.findall(data), dtype=np.float64).reshape(-1, 3)
        vt = np.array(_VT.findall(data), dtype=np.float64).reshape(-1, 2)
    except ValueError as e:
        raise AssetError(f"{where}: unreadable vertex line ({e})") from None
    rows = _F.findall(data)
    if len(rows) != len(_ANY_F.findall(data)):
        raise AssetError(f"{where}: faces must be triangles 'f v/vt v/vt v/vt' (positive indices)")
    faces = np.array(rows, dtype=np.int64).reshape(-1, 3, 2)
    faces -= 1
    if faces.size and (faces.min() < 0 or faces[..., 0].max() >= len(v) or faces[..., 1].max() >= len(vt)):
        raise AssetError(f"{where}: face index out of range")
    return v, vt, faces


# a quad's triangles T0 = (V00, V10, V11), T1 = (V00, V11, V01) as corner indices
TRIANGLE_CORNERS = np.array([[0, 1, 2], [0, 2, 3]])


def page_quads(page: dict, patch: int, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Corners of one manifest page's quads from its geometry file's bytes ``data``.

    Returns: ``(corners [Q, 4, 3], uvs [Q, 4, 2])`` float64, corners V00, V10, V11, V01. A
    format-1 OBJ must hold the baker's layout (two triangles per quad sharing V00 and V11).
    """
    name, q = geometry_file(page), int(page["quads"])
    if "mesh" in page:
        try:
            corners = parse_mesh(data, q, page["vertices"], name)
        except ValueError as e:
            raise AssetError(str(e)) from None
        w, h, p = int(page["width"]), int(page["height"]), int(patch)
        if p < 2 or w % p or h % p or (w // p) * (h // p) < q:
            raise AssetError(f"{name}: the manifest says a {w}x{h} page of {p}-texel patches, which "
                             f"cannot hold {q} quads")
        pg = Page(index=0, first=0, count=q, cols=w // p, rows=h // p, patch=p)
        return corners, corner_uvs(pg)
    pos, uv = _obj_triangles(data, name, q)
    t0, t1 = pos[0::2], pos[1::2]
    if not (np.array_equal(t0[:, 0], t1[:, 0]) and np.array_equal(t0[:, 2], t1[:, 1])):
        raise AssetError(f"{name}: its triangles are not the quads (V00, V10, V11), (V00, V11, V01) of a bake")
    return (np.concatenate([t0, t1[:, 2:]], axis=1), np.concatenate([uv[0::2], uv[1::2, 2:]], axis=1))


def page_triangles(page: dict, patch: int, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """``(positions [T, 3, 3], uvs [T, 3, 2])`` float64 of one page's triangles (see
    :func:`page_quads`; a format-1 OBJ may be any triangle list)."""
    if "mesh" not in page:
        return _obj_triangles(data, geometry_file(page), int(page["quads"]))
    corners, uvs = page_quads(page, patch, data)
    return (corners[:, TRIANGLE_CORNERS].reshape(-1, 3, 3), uvs[:, TRIANGLE_CORNERS].reshape(-1, 3, 2))


def _obj_triangles(data: bytes, name: str, quads: int) -> tuple[np.ndarray, np.ndarray]:
    v, vt, faces = parse_obj(data, name)
    if faces.shape[0] != 2 * quads:
        raise AssetError(f"{name} has {faces.shape[0]} triangles, the manifest says {quads} quads")
    return v[faces[..., 0]], vt[faces[..., 1]]


def load_mlp(d: dict, layout: dict | None = None) -> list:
    """``mlp.json`` dict -> ``[(W [in, out], b [out])]`` float32 tensors, checked against the
    manifest's ``layers`` when given."""
    layers, i = [], 0
    while f"{i}_weights" in d:
        w = torch.tensor(d[f"{i}_weights"], dtype=torch.float32)
        b = torch.tensor(d[f"{i}_bias"], dtype=torch.float32)
        if w.ndim != 2 or b.shape != (w.shape[1],) or (layers and layers[-1][0].shape[1] != w.shape[0]):
            raise AssetError(f"mlp.json: layer {i} has inconsistent shapes {tuple(w.shape)}, {tuple(b.shape)}")
        layers.append((w, b))
        i += 1
    if not layers:
        raise AssetError("mlp.json has no layers (expected 0_weights, 0_bias, ...)")
    widths = [layers[0][0].shape[0]] + [w.shape[1] for w, _ in layers]
    if layout and layout.get("layers") and list(layout["layers"]) != widths:
        raise AssetError(f"mlp.json has layers {widths}, the manifest says {layout['layers']}")
    return layers


def _read_png(path: Path, width: int, height: int) -> np.ndarray:
    from PIL import Image

    try:
        with Image.open(path) as im:
            if im.mode != "RGBA":
                raise AssetError(f"{path.name}: expected an RGBA PNG, got mode {im.mode}")
            arr = np.asarray(im)
    except OSError as e:
        # PIL's message names the whole path: say what is wrong with the file by its name only
        what = "truncated" if "truncated" in str(e) else "damaged or not a PNG"
        raise AssetError(f"{path.name}: unreadable PNG ({what}): bake the asset again") from None
    if arr.shape != (height, width, 4):
        raise AssetError(f"{path.name} is {arr.shape[1]}x{arr.shape[0]}, the manifest says {width}x{height}")
    return arr


def load_asset(root, device="cpu") -> Asset:
    """Read the asset directory ``root`` (raises :class:`AssetError` with the reason)."""
    root = Path(root)
    man = read_manifest(root)
    tris, uvs, pages, tex, starts, sizes, start = [], [], [], [], [], [], 0
    for i, pg in enumerate(man["pages"]):
        for name in page_file_names(pg):
            if not (root / name).is_file():
                raise AssetError(f"{root}: {name} (page {i}) is missing")
        pos, uv = page_triangles(pg, man["patch"], (root / geometry_file(pg)).read_bytes())
        tris.append(torch.from_numpy(pos).float())
        uvs.append(torch.from_numpy(uv).float())
        pages.append(torch.full((pos.shape[0],), i, dtype=torch.long))
        w, h = int(pg["width"]), int(pg["height"])
        f0, f1 = _read_png(root / pg["feat0"], w, h), _read_png(root / pg["feat1"], w, h)
        tex.append(torch.from_numpy(np.concatenate([f0, f1], axis=-1).reshape(-1, 8)))
        starts.append(start)
        sizes.append((w, h))
        start += w * h
    mlp_path = root / man["mlp"].get("file", "mlp.json")
    if not mlp_path.is_file():
        raise AssetError(f"{root}: {mlp_path.name} is missing")
    layers = load_mlp(json.loads(mlp_path.read_text()), man["mlp"])
    asset = Asset(
        root=root, manifest=man,
        triangles=torch.cat(tris) if tris else torch.zeros(0, 3, 3),
        uvs=torch.cat(uvs) if uvs else torch.zeros(0, 3, 2),
        page=torch.cat(pages) if pages else torch.zeros(0, dtype=torch.long),
        texels=torch.cat(tex) if tex else torch.zeros(0, 8, dtype=torch.uint8),
        page_start=torch.tensor(starts, dtype=torch.long),
        page_size=torch.tensor(sizes, dtype=torch.long).reshape(-1, 2),
        layers=layers, background=torch.tensor(man["background"], dtype=torch.float32),
        supersample=int(man["supersample"]))
    return asset.to(device)
