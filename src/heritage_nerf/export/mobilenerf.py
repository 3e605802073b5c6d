"""A folder that the published MobileNeRF web viewers (``view_synthetic.html``,
``view_forwardfacing.html``, ``view_unbounded.html`` of google-research/jax3d) render correctly.

Those viewers read the same file names and OBJ / PNG / ``mlp.json`` layout as our asset, but
differ in three conventions (docs/asset-format.md, "Compatibility"):

1. **Axes and placement.** Each viewer has a fixed start camera, near / far planes and orbit
   target, in OBJ units, with +y up. The export maps our world to OBJ coordinates by one
   similarity ``p_obj = s * R @ (p_world - c) + t``: ``R`` turns the world's up axis (+z by
   default) into +y and the world's -y (the front of a Blender scene) towards the start camera,
   so for a z-up scene the OBJ holds ``(x, z, -y)`` as MobileNeRF's own exports do; ``s`` and
   ``c`` fit the bounding sphere of the geometry into the sphere that viewer's camera sees whole
   (:data:`VIEWERS`), centred on its orbit target ``t``. ``export.json`` records the 4 x 4
   (row-major) matrix of this map as ``world_to_export``.
2. **View direction.** The viewers feed the MLP a swizzle of the OBJ-space ray direction
   (synthetic and unbounded: ``(x, -z, y)``; forward-facing: ``(x, y, z)``). The rotation from
   our world is folded into the direction rows of the first layer (``W_d' = S R W_d``), so the
   network sees our world direction whatever the viewer's swizzle.
3. **Alpha.** The viewers clear their G-buffer to alpha 0.5 to mark empty pixels and read the
   alpha of both feature PNGs as ``2a - 1``; the export stores ``a = (f + 1) / 2`` (rounded up to
   the next 1/255, so a feature reads back within 1/255). RGB channels are unchanged and empty
   texels stay all-zero (``feat0.r == 0`` is their discard test, as ours).

What the viewers still do differently (not fixable in the files): they resolve a pixel's 2 x 2
sub-samples by averaging features *and* directions over all four with uncovered ones as zero
(ours averages over the covered ones and normalises the direction), which changes colours only
at silhouettes; and they blend with white, whatever the asset's background.
"""

from __future__ import annotations

import io
import json
import math
import re
from dataclasses import dataclass

import numpy as np

from heritage_nerf.bake.manifest import geometry_file
from heritage_nerf.bake.obj import obj_bytes
from heritage_nerf.export.source import ExportError, read_asset


@dataclass(frozen=True)
class ViewerSpec:
    """One published viewer's fixed camera, in OBJ units (its ``object_rescale`` divided out)."""

    file: str
    camera: tuple[float, float, float]
    """start camera position, relative to the object's origin"""
    target: tuple[float, float, float]
    """orbit target (the centre the bounding sphere is placed on)"""
    fov: float
    """vertical field of view, degrees"""
    near: float
    far: float
    size: tuple[int, int]
    """canvas ``(width, height)``, pixels"""
    radius: float
    """radius the geometry's bounding sphere is scaled to: whole in view and within near / far"""
    swizzle: tuple[tuple[float, float, float], ...]
    """``S``: MLP direction input = ``S @ (OBJ-space ray direction)``"""
    name_hint: str
    """folder name the viewer expects (``NAME_phone``, opened with ``?obj=NAME``)"""


_SWAP_YZ = ((1.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0))
_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

#: The three published viewers. Camera and target in object coordinates: synthetic (camera at
#: (0, 2, 3.464), fov 39, near 2, far 6: a sphere of 1.3 around the origin is whole at any orbit
#: angle); forward-facing (object moved by +1 in z, camera at z = 1: the camera sits at the
#: object's origin and orbits (0, 0, -1), fov 50, near 0.5); unbounded (camera and object offsets
#: per scene name: only its five scenes have a usable camera, so the export uses "gardenvase":
#: camera (1.0, 0.4, 0) - object offset (0.07, 0.4, 0.05), fov 47, near 0.5).
VIEWERS = {
    "synthetic": ViewerSpec("view_synthetic.html", (0.0, 2.0, 3.464), (0.0, 0.0, 0.0), 39.0, 2.0, 6.0,
                            (800, 800), 1.3, _SWAP_YZ, "NAME"),
    "forwardfacing": ViewerSpec("view_forwardfacing.html", (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), 50.0, 0.5,
                                25.0, (1008, 756), 0.4, _IDENTITY, "NAME"),
    "unbounded": ViewerSpec("view_unbounded.html", (0.93, 0.0, -0.05), (-0.07, -0.4, -0.05), 47.0, 0.5,
                            25.0, (1256, 828), 0.4, _SWAP_YZ, "gardenvase"),
}

_V_LINE = re.compile(rb"^v[ \t]+(\S+)[ \t]+(\S+)[ \t]+(\S+)[ \t]*$", re.M)


def up_rotation(up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``[3, 3]`` rotation (rows = OBJ axes in world coordinates) taking ``up`` to +y and keeping
    world +x as OBJ +x where it can (for up = +z: ``(x, y, z) -> (x, z, -y)``)."""
    u = np.asarray(up, dtype=np.float64)
    if u.shape != (3,) or not np.isfinite(u).all() or np.linalg.norm(u) < 1e-9:
        raise ExportError(f"up must be a non-zero 3-vector, not {up!r}")
    u = u / np.linalg.norm(u)
    x = np.array([1.0, 0.0, 0.0])
    if abs(u @ x) > 0.9:  # up is (nearly) the x axis: keep world y as OBJ x instead
        x = np.array([0.0, 1.0, 0.0])
    x = x - (x @ u) * u
    x /= np.linalg.norm(x)
    return np.stack([x, u, np.cross(x, u)])


def obj_vertices(obj: bytes) -> np.ndarray:
    """``[V, 3]`` float64 positions of the ``v`` lines of an OBJ."""
    return np.array(_V_LINE.findall(obj), dtype=np.float64).reshape(-1, 3)


def fit_similarity(points: np.ndarray, spec: ViewerSpec, rotation: np.ndarray) -> np.ndarray:
    """``[4, 4]`` world -> OBJ similarity ``s R (p - c) + t`` fitting ``points [N, 3]`` (world)
    into the sphere of radius ``spec.radius`` around ``spec.target``: ``c`` is the centre of
    their bounding box and ``s = radius / max |p - c|``."""
    lo, hi = points.min(0), points.max(0)
    centre = (lo + hi) / 2
    extent = float(np.linalg.norm(points - centre, axis=1).max())
    scale = spec.radius / max(extent, 1e-9)
    m = np.eye(4)
    m[:3, :3] = scale * rotation
    m[:3, 3] = np.asarray(spec.target) - scale * rotation @ centre
    return m


def object_points(points: np.ndarray, manifest: dict) -> np.ndarray:
    """The ``points [N, 3]`` inside the manifest's training cube (the object box of a contracted
    scene space, whose shell quads reach far beyond it), or all of them when none is. The fit
    uses these, so a scene's far background does not shrink the object in the viewer (the
    viewer's far plane cuts that background instead)."""
    cube = manifest.get("cube") or {}
    try:
        centre, half = np.asarray(cube["centre"], dtype=np.float64), float(cube["half"])
    except (KeyError, TypeError, ValueError):
        return points
    inside = (np.abs(points - centre) <= half * (1 + 1e-6)).all(1)
    return points[inside] if inside.any() else points


def _rgba(png: bytes) -> np.ndarray:
    from PIL import Image

    with Image.open(io.BytesIO(png)) as im:
        if im.mode != "RGBA":
            raise ExportError(f"feature PNG in mode {im.mode}, expected RGBA (bake the asset again)")
        return np.array(im)


def alpha_to_viewer(arr: np.ndarray, occupied: np.ndarray) -> bytes:
    """PNG bytes of the ``[H, W, 4]`` uint8 feature image with alpha ``q`` stored as
    ``ceil((q + 255) / 2)`` where ``occupied [H, W]`` (feat0.r > 0; the viewers read ``2a - 1``);
    empty texels stay all zero."""
    from heritage_nerf.files import png_bytes

    arr = arr.copy()
    a = arr[..., 3].astype(np.int32)
    arr[..., 3] = np.where(occupied, (a + 256) // 2, 0).astype(np.uint8)
    return png_bytes(arr)


def fold_direction(mlp: dict, matrix: np.ndarray) -> dict:
    """``mlp.json`` with the first layer's direction rows (inputs 8..10) replaced by
    ``matrix @ W_d``, so that ``MLP'(f, matrix^-T d) == MLP(f, d)`` for a rotation ``matrix``."""
    out = dict(mlp)
    w = np.asarray(mlp["0_weights"], dtype=np.float64)
    if w.ndim != 2 or w.shape[0] != 11:
        raise ExportError(f"mlp.json: the MobileNeRF viewers need 11 inputs (8 features + 3 "
                          f"direction), this asset has {w.shape[0] if w.ndim == 2 else '?'}")
    w = w.copy()
    w[8:11] = matrix @ w[8:11]
    out["0_weights"] = w.tolist()
    return out


def mobilenerf_files(asset_dir, viewer: str = "synthetic", up=(0.0, 0.0, 1.0)) -> dict[str, bytes]:
    """The export folder of the asset in ``asset_dir`` for one viewer, as ``{name: bytes}``.

    Args:
        asset_dir: a directory written by ``hnerf bake``.
        viewer: ``synthetic`` (object scenes; the default), ``forwardfacing`` or ``unbounded``.
        up: the world's up direction (our Blender and capture scenes: +z).
    Returns: ``shape{i}.obj``, ``shape{i}.pngfeat0.png``, ``shape{i}.pngfeat1.png`` per page,
        ``mlp.json`` (weights + ``obj_num``), ``export.json`` and ``README.md``.
    """
    if viewer not in VIEWERS:
        raise ExportError(f"unknown MobileNeRF viewer {viewer!r}: choose one of {', '.join(VIEWERS)}")
    spec = VIEWERS[viewer]
    asset = read_asset(asset_dir)
    man = asset.manifest
    mlp = json.loads(asset.files[asset.mlp_name])
    if any(f"{i}_weights" not in mlp for i in range(3)) or "3_weights" in mlp:
        raise ExportError("the MobileNeRF viewers run a 3-layer colour MLP; this asset's has another "
                          f"depth (layers {man['mlp'].get('layers')})")
    rot = up_rotation(up)
    from heritage_nerf.render.asset import AssetError, page_quads

    try:
        quads = [page_quads(p, man["patch"], asset.files[geometry_file(p)]) for p in man["pages"]]
    except AssetError as e:
        raise ExportError(str(e)) from None
    points = np.concatenate([c.reshape(-1, 3) for c, _ in quads]) if quads else np.zeros((0, 3))
    if points.size == 0:
        raise ExportError(f"{asset.root}: the asset has no vertices to export")
    m = fit_similarity(object_points(points, man), spec, rot)
    files = {}
    for i, (p, (corners, uvs)) in enumerate(zip(man["pages"], quads)):
        # the viewers load shape{i}.obj (three.js OBJLoader), 6 decimals as MobileNeRF writes
        moved = corners @ m[:3, :3].T + m[:3, 3]
        files[f"shape{i}.obj"] = obj_bytes(moved, uvs, position_format="%.6f")
        f0, f1 = _rgba(asset.files[p["feat0"]]), _rgba(asset.files[p["feat1"]])
        occupied = f0[..., 0] > 0  # an occupied texel's feat1 may be all zero
        files[f"shape{i}.pngfeat0.png"] = alpha_to_viewer(f0, occupied)
        files[f"shape{i}.pngfeat1.png"] = alpha_to_viewer(f1, occupied)
    folded = fold_direction(mlp, np.asarray(spec.swizzle) @ rot)
    folded["obj_num"] = len(man["pages"])
    files["mlp.json"] = json.dumps(folded).encode()
    scale = float(np.cbrt(np.linalg.det(m[:3, :3])))
    info = {
        "format": "heritage-nerf mobilenerf export", "version": 1, "viewer": viewer,
        "viewer_file": spec.file,
        "world_to_export": m.tolist(),
        "scale": scale, "up": [float(x) for x in np.asarray(up, dtype=float)],
        # the asset's metric scale (measure/scale); export units are world units times "scale"
        "metric_scale": man.get("scale"),
        "metres_per_export_unit": (man["scale"]["metres_per_unit"] / scale
                                   if (man.get("scale") or {}).get("metres_per_unit") else None),
        "conventions": {
            "positions": "p_obj = world_to_export @ [p_world, 1] (row-major 4x4)",
            "feature_alpha": "a = ceil((q + 255) / 2) / 255 on occupied texels; the viewer reads 2a - 1",
            "mlp_direction": "first-layer rows 8..10 = S @ R @ W_d (S: the viewer's direction "
                             "swizzle, R: world -> OBJ rotation)",
        },
        "viewer_camera": {"position": list(spec.camera), "target": list(spec.target), "fov_y": spec.fov,
                          "near": spec.near, "far": spec.far, "size": list(spec.size)},
        "pages": len(man["pages"]), "counts": man.get("counts", {}),
        "background": man.get("background"),
    }
    files["export.json"] = (json.dumps(info, indent=2) + "\n").encode()
    files["README.md"] = _readme(viewer, spec, man, scale).encode()
    return files


def default_camera_fits(world_to_export: np.ndarray, points: np.ndarray, spec: ViewerSpec) -> bool:
    """Whether ``points`` (world) are all between the near and far planes of ``spec``'s start
    camera and inside its field of view (for the export tests)."""
    p = points @ world_to_export[:3, :3].T + world_to_export[:3, 3]
    cam, tgt = np.asarray(spec.camera), np.asarray(spec.target)
    fwd = (tgt - cam) / np.linalg.norm(tgt - cam)
    depth = (p - cam) @ fwd
    lateral = np.linalg.norm((p - cam) - depth[:, None] * fwd, axis=1)
    half = math.radians(spec.fov / 2)
    return bool((depth > spec.near).all() and (depth < spec.far).all()
                and (lateral <= depth * math.tan(half)).all())


def _readme(viewer: str, spec: ViewerSpec, man: dict, scale: float) -> str:
    name = spec.name_hint
    bg = man.get("background")
    return f"""# MobileNeRF viewer export ({viewer})

Made by `hnerf export --format mobilenerf --viewer {viewer}` from a heritage-nerf asset
({sum(int(p['quads']) for p in man['pages'])} quads, {len(man['pages'])} page(s)).

## How to view
1. Get `{spec.file}` from google-research/jax3d (`jax3d/projects/mobilenerf/`). Its imports load
   three.js from unpkg without a version; three.js r172 removed `WebGLMultipleRenderTargets`,
   which it uses, so pin them to 0.160 (`https://unpkg.com/three@0.160.0?module`, and the same
   for the `examples/jsm/...` imports).
2. Put this folder next to it, named `{name}_phone` (the viewer loads `{name}_phone/...`).
3. Serve the folder that holds both (`python3 -m http.server`) and open
   `{spec.file}?obj={name}`.
{"" if viewer != "unbounded" else '''
The unbounded viewer has a usable start camera only for its own five scenes, chosen by name;
this export is placed for its "gardenvase" camera, so the folder must be `gardenvase_phone`.
'''}
## What differs from the heritage-nerf viewer
- Coordinates: `export.json` holds `world_to_export`, the 4x4 (row-major) similarity from the
  scene's world to this OBJ (uniform scale {scale:.6g}, +y up), to map cameras into this viewer.
- The feature PNGs' alpha holds `(f + 1) / 2` (the viewer reads `2a - 1`), and the MLP's
  direction weights are rotated to this viewer's axes: colours match the heritage-nerf viewer
  within quantisation, except at silhouettes, where this viewer averages a pixel's sub-samples
  over all four (empty ones as zero).
- This viewer always blends with white; the asset's background is {bg}.
"""
