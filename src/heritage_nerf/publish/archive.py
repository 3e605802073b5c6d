"""The archival package: a BagIt bag (RFC 8493) of a model with everything needed to judge and
reuse it, as ``{relative path: bytes}`` (written by :mod:`heritage_nerf.export.output`, as a
folder or a zip of one).

Layout::

    bagit.txt  bag-info.txt  manifest-sha256.txt  tagmanifest-sha256.txt
    data/README.txt                what is where, and how it was made
    data/photos/...                the original photos (or, with photos="pointer", none: only
    data/photos.json                 this list of their names, SHA-256 and sizes)
    data/capture/transforms*.json  the posed scene (cameras as used for training)
    data/capture/colmap/*.txt      the COLMAP model in its text format (cameras, images, points3D)
    data/capture/sparse_points.ply the SfM points (normalised world), when the capture has them
    data/model/model.glb           glTF binary (the glb export, as it is)
    data/model/model.obj .mtl      a textured OBJ (the glb's mesh and RGB texture, glTF frame)
    data/model/texture{i}.png
    data/asset/...                 the native asset (docs/asset-format.md)
    data/paradata.json  data/metadata.jsonld  data/annotations.json  data/tours.json
    data/measurements.json
"""

from __future__ import annotations

import hashlib
import io
import json
import struct
import time
from pathlib import Path

import numpy as np

from heritage_nerf.publish import PublishError

BAGIT_VERSION = "1.0"


def _json(obj) -> bytes:
    return (json.dumps(obj, indent=2, ensure_ascii=False, allow_nan=False) + "\n").encode()


def read_glb(blob: bytes) -> tuple[dict, bytes]:
    """``(json, bin)`` chunks of a glb."""
    n, kind = struct.unpack_from("<I4s", blob, 12)
    if blob[:4] != b"glTF" or kind != b"JSON":
        raise PublishError("not a glb file")
    doc = json.loads(blob[20:20 + n])
    m, _ = struct.unpack_from("<I4s", blob, 20 + n)
    return doc, blob[28 + n:28 + n + m]


def glb_to_obj(blob: bytes) -> dict[str, bytes]:
    """A textured OBJ of a glb written by the glb export: ``model.obj``, ``model.mtl`` and one RGB
    ``texture{i}.png`` per primitive (alpha dropped: empty texels are never sampled by a face)."""
    from PIL import Image

    doc, bin_ = read_glb(blob)

    def view(i: int) -> bytes:
        bv = doc["bufferViews"][i]
        return bin_[bv.get("byteOffset", 0):bv.get("byteOffset", 0) + bv["byteLength"]]

    def accessor(i: int, dtype, width: int) -> np.ndarray:
        a = doc["accessors"][i]
        return np.frombuffer(view(a["bufferView"]), dtype).reshape(a["count"], width)

    obj, mtl, files, base = ["mtllib model.mtl"], [], {}, 1
    for i, prim in enumerate(doc["meshes"][0]["primitives"]):
        pos = accessor(prim["attributes"]["POSITION"], np.float32, 3)
        uv = accessor(prim["attributes"]["TEXCOORD_0"], np.float32, 2)
        idx = accessor(prim["indices"], np.uint32, 1).reshape(-1, 3)
        tex = doc["materials"][prim["material"]]["pbrMetallicRoughness"]["baseColorTexture"]["index"]
        png = view(doc["images"][doc["textures"][tex]["source"]]["bufferView"])
        buf = io.BytesIO()
        with Image.open(io.BytesIO(png)) as im:
            im.convert("RGB").save(buf, "PNG", optimize=True)
        files[f"texture{i}.png"] = buf.getvalue()
        mtl += [f"newmtl page{i}", "Ka 1 1 1", "Kd 1 1 1", "Ks 0 0 0", "illum 0", f"map_Kd texture{i}.png", ""]
        obj += [f"o page{i}", f"usemtl page{i}"]
        obj += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in pos.tolist()]
        obj += [f"vt {u:.6f} {1 - v:.6f}" for u, v in uv.tolist()]  # OBJ: v runs up the image
        obj += [f"f {a + base}/{a + base} {b + base}/{b + base} {c + base}/{c + base}" for a, b, c in idx.tolist()]
        base += len(pos)
    files["model.obj"] = ("\n".join(obj) + "\n").encode()
    files["model.mtl"] = ("\n".join(mtl)).encode()
    return files


def _quat_wxyz(r: np.ndarray) -> list[float]:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    t = np.trace(r)
    if t > 0:
        s = 2 * np.sqrt(t + 1)
        q = [s / 4, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2 * np.sqrt(1 + r[i, i] - r[j, j] - r[k, k])
        q = [0.0] * 4
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i], q[1 + j], q[1 + k] = s / 4, (r[j, i] + r[i, j]) / s, (r[k, i] + r[i, k]) / s
    q = np.asarray(q) / np.linalg.norm(q)
    return (q if q[0] >= 0 else -q).tolist()


def colmap_text_from_transforms(scene_dir: Path) -> dict[str, bytes]:
    """A COLMAP text model (``cameras.txt``, ``images.txt``, ``points3D.txt``) of a scene whose poses
    were given (no SfM model): one PINHOLE camera per frame, world-to-camera in COLMAP's axes (x
    right, y down, z forward: OpenGL's with y and z flipped), no points."""
    cams, imgs, n = ["# CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]"], ["# IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, "
                                                                     "CAMERA_ID, NAME", "# POINTS2D[] (none)"], 0
    from PIL import Image

    for t in sorted(scene_dir.glob("transforms*.json")):
        d = json.loads(t.read_text())
        for f in d.get("frames", []):
            p = scene_dir / f["file_path"]
            p = p if p.suffix else p.with_suffix(".png")
            if not p.is_file():
                continue
            n += 1
            w, h = (int(f.get("w", d.get("w", 0))), int(f.get("h", d.get("h", 0))))
            if not (w and h):
                with Image.open(p) as im:
                    w, h = im.size
            fx = f.get("fl_x", d.get("fl_x")) or 0.5 * w / np.tan(0.5 * float(d["camera_angle_x"]))
            fy = f.get("fl_y", d.get("fl_y")) or fx
            cx, cy = f.get("cx", d.get("cx", w / 2)), f.get("cy", d.get("cy", h / 2))
            cams.append(f"{n} PINHOLE {w} {h} {fx:.6f} {fy:.6f} {cx:.6f} {cy:.6f}")
            c2w = np.asarray(f["transform_matrix"], np.float64) @ np.diag([1.0, -1.0, -1.0, 1.0])
            w2c = np.linalg.inv(c2w)
            q, tr = _quat_wxyz(w2c[:3, :3]), w2c[:3, 3]
            name = p.relative_to(scene_dir).as_posix()
            imgs.append(f"{n} " + " ".join(f"{v:.9f}" for v in [*q, *tr]) + f" {n} {name}")
            imgs.append("")
    return {"cameras.txt": ("\n".join(cams) + "\n").encode(), "images.txt": ("\n".join(imgs) + "\n").encode(),
            "points3D.txt": b"# POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] (poses were given: no points)\n"}


def colmap_text(scene_dir: Path) -> dict[str, bytes]:
    """The scene's COLMAP model as text: the SfM model (``colmap/sparse/0``, written by pycolmap)
    or, for a scene with given poses, :func:`colmap_text_from_transforms`."""
    import tempfile

    model = scene_dir / "colmap" / "sparse" / "0"
    if not model.is_dir():
        return colmap_text_from_transforms(scene_dir)
    import pycolmap

    with tempfile.TemporaryDirectory() as tmp:
        pycolmap.Reconstruction(str(model)).write_text(tmp)
        return {p.name: p.read_bytes() for p in sorted(Path(tmp).iterdir()) if p.is_file()}


_README = """\
An archival package of a 3D model made with heritage-nerf (hnerf export --format archive).
It is a BagIt bag (RFC 8493): bagit.txt says so; manifest-sha256.txt holds the SHA-256 of every
file under data/, tagmanifest-sha256.txt those of the tag files. Check it with any BagIt tool
(python: bagit.Bag(PATH).validate()).

Title: {title}
Rights: {rights}
Made: {made}

data/photos/, photos.json       the input photos ({photo_note}) and their SHA-256
data/capture/                   the posed scene: transforms*.json (cameras, OpenGL axes, training
                                world), colmap/ (the COLMAP model, text format), sparse_points.ply
data/model/model.glb            glTF 2.0 binary, +y up ({units})
data/model/model.obj, .mtl      the same mesh with its RGB texture (texture*.png), same frame
data/asset/                     the native asset (heritage-nerf asset format 1: mesh, feature
                                textures and the colour network the real-time viewer runs)
data/paradata.json              how the model was made: inputs, capture, software, training,
                                evaluation, scale, transforms (docs/publish.md maps each field to
                                CIDOC-CRM / CRMdig)
data/metadata.jsonld            Dublin Core + Europeana EDM, JSON-LD with an inline @context
data/annotations.json           notes pinned to 3D points (asset world)
data/tours.json                 guided tours: saved cameras with text
data/measurements.json          measurements (asset world; metres when a scale is set)
"""


def bag_files(payload: dict[str, bytes], info: dict[str, str]) -> dict[str, bytes]:
    """``payload`` (paths under ``data/``) with the BagIt tag files: the declaration, bag-info
    (with ``Payload-Oxum`` and ``Bagging-Date``), the SHA-256 payload and tag manifests."""
    files = {f"data/{k}": v for k, v in payload.items()}
    lines = [f"{hashlib.sha256(v).hexdigest()}  {k}" for k, v in sorted(files.items())]
    files["bagit.txt"] = f"BagIt-Version: {BAGIT_VERSION}\nTag-File-Character-Encoding: UTF-8\n".encode()
    meta = {"Bagging-Date": time.strftime("%Y-%m-%d"), "Bag-Software-Agent": "heritage-nerf",
            "Payload-Oxum": f"{sum(len(v) for v in payload.values())}.{len(payload)}", **info}
    files["bag-info.txt"] = "".join(f"{k}: {' '.join(str(v).split())}\n" for k, v in meta.items()).encode()
    files["manifest-sha256.txt"] = ("\n".join(lines) + "\n").encode()
    tags = [f"{hashlib.sha256(files[k]).hexdigest()}  {k}"
            for k in ("bag-info.txt", "bagit.txt", "manifest-sha256.txt")]
    files["tagmanifest-sha256.txt"] = ("\n".join(tags) + "\n").encode()
    return files


def archive_files(asset_dir, *, metadata: dict, paradata: dict, annotations: list[dict], tours: list[dict],
                  measurements: list[dict] | None = None, scene_dir=None, photos: list[tuple[str, Path]] | None = None,
                  copy_photos: bool = True, glb: bytes | None = None, jsonld: dict | None = None) -> dict[str, bytes]:
    """The bag's files as ``{relative path: bytes}``.

    Args:
        asset_dir: the baked asset. metadata: the project's fields; paradata: its paradata.
        annotations, tours, measurements: checked records (stored as given).
        scene_dir: the capture (transforms, COLMAP model, sparse points), or None.
        photos: ``[(name, path)]`` of the original photos (default: those of the paradata's inputs
            found in ``scene_dir``); copy_photos False keeps only their names and hashes.
        glb: the glb bytes (default: the glb export of the asset); jsonld: the metadata document.
    """
    from heritage_nerf.export.gltf import glb_bytes
    from heritage_nerf.export.source import read_asset

    asset = read_asset(asset_dir)
    scene_dir = Path(scene_dir) if scene_dir else None
    if photos is None and scene_dir is not None:
        photos = [(i["name"], scene_dir / i["name"]) for i in paradata["inputs"] if (scene_dir / i["name"]).is_file()]
    photos = photos or []
    by_name = {i["name"]: i for i in paradata["inputs"]}
    payload: dict[str, bytes] = {}
    listed = []
    for name, path in photos:
        blob = Path(path).read_bytes()
        digest = hashlib.sha256(blob).hexdigest()
        if name in by_name and by_name[name]["sha256"] != digest:
            raise PublishError(f"photo {name} changed since its paradata was recorded (hash differs)")
        listed.append({"name": name, "sha256": digest, "bytes": len(blob)})
        if copy_photos:
            payload[f"photos/{name}"] = blob
    payload["photos.json"] = _json({"copied": copy_photos, "photos": listed})
    if scene_dir is not None:
        for t in sorted(scene_dir.glob("transforms*.json")):
            payload[f"capture/{t.name}"] = t.read_bytes()
        for name, blob in colmap_text(scene_dir).items():
            payload[f"capture/colmap/{name}"] = blob
        if (scene_dir / "sparse_points.ply").is_file():
            payload["capture/sparse_points.ply"] = (scene_dir / "sparse_points.ply").read_bytes()
        if (scene_dir / "capture_report.json").is_file():
            payload["capture/capture_report.json"] = (scene_dir / "capture_report.json").read_bytes()
    glb = glb if glb is not None else glb_bytes(asset_dir, {k: v for k, v in metadata.items() if isinstance(v, str)})
    payload["model/model.glb"] = glb
    payload.update({f"model/{k}": v for k, v in glb_to_obj(glb).items()})
    payload.update({f"asset/{k}": v for k, v in asset.files.items()})
    payload["paradata.json"] = _json(paradata)
    if jsonld is not None:
        payload["metadata.jsonld"] = _json(jsonld)
    payload["metadata.json"] = _json(metadata)
    payload["annotations.json"] = _json(annotations)
    payload["tours.json"] = _json(tours)
    payload["measurements.json"] = _json(measurements or [])
    mpu = paradata.get("scale", {}).get("metres_per_unit")
    payload["README.txt"] = _README.format(
        title=metadata.get("title") or "(untitled)", rights=metadata.get("licence") or "(none given)",
        made=paradata.get("made"), photo_note="copied" if copy_photos else "not copied: names and hashes only",
        units=f"metres ({mpu} m per world unit)" if mpu else "world units: no metric scale was set").encode()
    info = {"External-Description": f"3D model: {metadata.get('title') or '(untitled)'}",
            "External-Identifier": str(metadata.get("identifier") or metadata.get("id") or ""),
            "Source-Organization": str(metadata.get("creator") or "")}
    return bag_files(payload, {k: v for k, v in info.items() if v})
