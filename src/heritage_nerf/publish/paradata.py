"""Paradata: how a model was made, recorded from the files each stage already writes, so that the
method behind the model can be judged (the London Charter) and archived with it.

``paradata.json`` has seven top-level keys (docs/publish.md maps each field to a CIDOC-CRM /
CRMdig class):

- ``inputs``: every input photo -- name, SHA-256 (computed here), bytes, pixel size, format and
  the EXIF camera (make, model, focal length, date) when the file has one;
- ``capture``: registered / total images, mean reprojection error (px), sparse points, what was
  skipped and why, which images SfM could not place, the method (SfM or given poses);
- ``software``: the installed versions of heritage-nerf, torch, pycolmap (and the COLMAP it
  wraps), numpy, Pillow, Python;
- ``training``: every setting (the run's ``config.json``), the machine it trained on, steps,
  training seconds, whether it finished;
- ``evaluation``: held-out metrics -- the platform's evaluation (PSNR / SSIM / LPIPS of the baked
  asset on held-out photos) when there is one, and the trainer's held-out PSNR at each stage;
- ``scale``: metres per world unit and how it was set (``none`` until a scale is set);
- ``transforms``: the chain from the photos' frame (the SfM or given world) to the asset's
  world and on to the glb's, each as a 4 x 4 row-major matrix with what it does.

:func:`build_paradata` reads and never writes; missing parts (a run without a capture report, an
asset without a scale) are recorded as such (``null`` / ``"none"``), never guessed.
"""

from __future__ import annotations

import copy
import hashlib
import json
import platform
import threading
import time
from importlib import metadata as importlib_metadata
from pathlib import Path

import numpy as np

PARADATA_FORMAT = 1
NO_SCALE = {"metres_per_unit": None, "method": "none", "residual": None}
_EXIF = {271: "make", 272: "model", 306: "datetime"}
_EXIF_IFD = {37386: "focal_length_mm", 41989: "focal_length_35mm", 36867: "datetime_original",
             33434: "exposure_s", 33437: "f_number"}


def _stat_key(path: Path):
    """``(path, bytes, mtime_ns)`` of a file, or ``(path, None, None)`` when it is not there."""
    try:
        st = Path(path).stat()
    except OSError:
        return (str(path), None, None)
    return (str(path), st.st_size, st.st_mtime_ns)


_SHA_CACHE: dict[tuple, str] = {}
_CACHE_LOCK = threading.Lock()


def sha256_file(path: Path, chunk: int = 1 << 20) -> str:
    """The file's SHA-256, remembered by (path, size, modification time): a photo is hashed once
    however often its project's paradata is asked for."""
    key = _stat_key(path)
    with _CACHE_LOCK:
        got = _SHA_CACHE.get(key)
    if got is not None:
        return got
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while b := f.read(chunk):
            h.update(b)
    digest = h.hexdigest()
    with _CACHE_LOCK:
        if len(_SHA_CACHE) > 100_000:
            _SHA_CACHE.clear()
        _SHA_CACHE[key] = digest
    return digest


def _num(v):
    try:
        f = float(v)
    except (TypeError, ValueError, ZeroDivisionError):
        return str(v)
    return round(f, 6) if np.isfinite(f) else None


def describe_image(path: Path, name: str | None = None) -> dict:
    """One input's record: name, sha256, bytes, width, height, format, exif (None without one)."""
    from PIL import Image

    rec = {"name": name or path.name, "sha256": sha256_file(path), "bytes": path.stat().st_size,
           "width": None, "height": None, "format": None, "exif": None}
    try:
        with Image.open(path) as im:
            rec["width"], rec["height"], rec["format"] = im.width, im.height, im.format
            ex = im.getexif()
            cam = {k: str(ex[t]).strip("\x00 ") for t, k in _EXIF.items() if t in ex}
            sub = ex.get_ifd(0x8769) if ex else {}
            cam.update({k: _num(sub[t]) if k != "datetime_original" else str(sub[t]) for t, k in _EXIF_IFD.items()
                        if t in sub})
            rec["exif"] = cam or None
    except OSError:  # a video or a file Pillow cannot read: its hash and size still identify it
        pass
    return rec


def _scene_images(scene_dir: Path) -> list[tuple[str, Path]]:
    """The images a scene's frames name (every split), relative to the scene."""
    seen: dict[str, Path] = {}
    for t in sorted(scene_dir.glob("transforms*.json")):
        for f in json.loads(t.read_text()).get("frames", []):
            p = scene_dir / f["file_path"]
            if not p.suffix:
                p = next((p.with_suffix(s) for s in (".png", ".jpg", ".jpeg", ".JPG") if p.with_suffix(s).is_file()), p)
            if p.is_file():
                seen.setdefault(p.relative_to(scene_dir).as_posix(), p)
    return sorted(seen.items())


def capture_stats(scene_dir: Path | None) -> dict:
    """Registered / total, reprojection error, points, skipped, from the capture report, or for a
    scene given with its poses (no SfM), what is true of it."""
    if scene_dir is None:
        return {"method": None, "total": None, "registered": None, "reprojection_error_px": None, "points": None,
                "skipped": [], "unregistered": [], "report": None}
    rep_path = scene_dir / "capture_report.json"
    points = int(len(np.load(scene_dir / "sparse_points.npy", mmap_mode="r"))) \
        if (scene_dir / "sparse_points.npy").is_file() else 0
    if rep_path.is_file():
        r = json.loads(rep_path.read_text())
        return {"method": f"structure from motion (COLMAP via pycolmap), {r.get('source', '?')}",
                "total": r.get("images_in"), "registered": r.get("images_registered"),
                "reprojection_error_px": r.get("mean_reprojection_error"), "points": r.get("points", points),
                "skipped": r.get("skipped", []), "unregistered": r.get("unregistered", []),
                "camera_model": r.get("camera_model"), "matcher": r.get("matcher"), "models": r.get("models"),
                "timings_s": r.get("timings", {}), "report": "capture_report.json"}
    n = len(_scene_images(scene_dir))
    return {"method": "poses given with the images (transforms.json); no structure from motion",
            "total": n, "registered": n, "reprojection_error_px": None, "points": points,
            "skipped": [], "unregistered": [], "report": None}


def software_versions() -> dict:
    """Versions of the installed packages that made the model (from the installed metadata)."""
    from heritage_nerf import __version__

    def ver(name):
        try:
            return importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            return None

    out = {"heritage-nerf": __version__, "torch": ver("torch"), "pycolmap": ver("pycolmap"), "colmap": None,
           "numpy": ver("numpy"), "pillow": ver("pillow"), "python": platform.python_version()}
    if out["pycolmap"]:
        try:
            import pycolmap

            out["colmap"] = str(getattr(pycolmap, "COLMAP_version", "")) or None
        except ImportError:
            pass
    return out


def training_record(run_dir: Path | None) -> dict:
    """Every setting, the machine, steps and seconds of a run (its config.json + checkpoint meta)."""
    if run_dir is None or not (run_dir / "config.json").is_file():
        return {"config": None, "machine": None, "steps": None, "seconds": None, "finished": None}
    cfg = json.loads((run_dir / "config.json").read_text())
    meta_p = run_dir / "checkpoint" / "meta.json"
    meta = json.loads(meta_p.read_text()) if meta_p.is_file() else {}
    return {"preset": cfg.get("preset"), "created": cfg.get("created"), "data": cfg.get("data"),
            "config": cfg.get("train"), "machine": cfg.get("machine") or {"device": meta.get("device")},
            "steps": meta.get("step"), "seconds": meta.get("elapsed"), "finished": meta.get("finished"),
            "images": meta.get("images"), "stage": meta.get("stage")}


def evaluation_record(run_dir: Path | None, evaluation: dict | None) -> dict:
    """The held-out figures: the asset's evaluation (given) and the trainer's held-out PSNR."""
    heldout = []
    if run_dir is not None and (run_dir / "metrics.jsonl").is_file():
        for line in (run_dir / "metrics.jsonl").read_text().splitlines():
            try:
                e = json.loads(line)
            except ValueError:
                continue
            if e.get("event") == "heldout":
                heldout.append({k: e.get(k) for k in ("step", "stage", "continuous", "binary", "views")})
    return {"asset": evaluation, "training_heldout_psnr": heldout,
            "split": "held-out photos (1 in 8 by default), never trained on"}


def _matrix(r: np.ndarray | None = None, t=None, s: float = 1.0) -> list[list[float]]:
    m = np.eye(4)
    m[:3, :3] = s * (np.eye(3) if r is None else np.asarray(r, np.float64))
    if t is not None:
        m[:3, 3] = s * np.asarray(t, np.float64)
    return [[round(float(v), 9) for v in row] for row in m]


def transform_chain(scene_dir: Path | None, scale: dict, up=(0.0, 0.0, 1.0)) -> list[dict]:
    """Each step from the photos' frame to the glb's, as ``{"from", "to", "matrix", "note"}``."""
    from heritage_nerf.export.mobilenerf import up_rotation

    norm = None
    if scene_dir is not None:
        for t in sorted(scene_dir.glob("transforms*.json")):
            norm = json.loads(t.read_text()).get("normalization") or norm
    steps = []
    if norm:
        steps.append({"from": "source world (the SfM / RGB-D reconstruction, per-photo poses in "
                              "colmap/ or the capture)", "to": "training world",
                      "matrix": _matrix(norm["rotation"], norm["translation"], norm["scale"]),
                      "note": norm.get("convention", "") + f"; source units: {norm.get('source_units')}"})
    else:
        steps.append({"from": "source world (the poses given in transforms.json)", "to": "training world",
                      "matrix": _matrix(), "note": "identity: the given poses are the training world"})
    steps.append({"from": "training world", "to": "asset world", "matrix": _matrix(),
                  "note": "identity: the bake keeps the training world and its units (docs/asset-format.md)"})
    mpu = scale.get("metres_per_unit")
    steps.append({"from": "asset world", "to": "glb (glTF, +y up" + (", metres)" if mpu else ", world units)"),
                  "matrix": _matrix(up_rotation(up), s=float(mpu) if mpu else 1.0),
                  "note": "the glb export's world_to_gltf" + (f" scaled by {mpu} m per unit" if mpu else "")})
    return steps


def build_paradata(*, scene_dir=None, run_dir=None, asset_dir=None, inputs: list[tuple[str, Path]] | None = None,
                   evaluation: dict | None = None, up=(0.0, 0.0, 1.0)) -> dict:
    """The paradata record (a JSON-ready dict with the seven keys of the module docstring).

    Args:
        scene_dir, run_dir, asset_dir: the capture, the training run and the baked asset (any may
            be None; what it would tell is then null).
        inputs: ``[(name, path)]`` of the original inputs (the platform's uploads); default: the
            images the scene's frames name.
        evaluation: the held-out evaluation of the asset (the platform's ``evaluation.json``).
    """
    scene_dir, run_dir, asset_dir = (Path(p) if p else None for p in (scene_dir, run_dir, asset_dir))
    if inputs is None:
        inputs = _scene_images(scene_dir) if scene_dir else []
    # rebuilt only when something it reads has changed (every file by size and time)
    key = _fingerprint(scene_dir, run_dir, asset_dir, inputs, evaluation, up)
    with _CACHE_LOCK:
        got = _PARADATA_CACHE.get(key)
    if got is not None:
        return copy.deepcopy(got)
    rec = _build(scene_dir, run_dir, asset_dir, inputs, evaluation, up)
    with _CACHE_LOCK:
        while len(_PARADATA_CACHE) >= 64:
            _PARADATA_CACHE.pop(next(iter(_PARADATA_CACHE)))
        _PARADATA_CACHE[key] = copy.deepcopy(rec)
    return rec


_PARADATA_CACHE: dict[tuple, dict] = {}


def _fingerprint(scene_dir, run_dir, asset_dir, inputs, evaluation, up) -> tuple:
    """What :func:`build_paradata` reads, as stat keys (and the evaluation and up as given)."""
    files = [Path(p) for _, p in inputs]
    if scene_dir is not None:
        files += sorted(scene_dir.glob("transforms*.json"))
        files += [scene_dir / "capture_report.json", scene_dir / "sparse_points.npy"]
    if run_dir is not None:
        files += [run_dir / "config.json", run_dir / "checkpoint" / "meta.json"]
    if asset_dir is not None:
        files.append(asset_dir / "manifest.json")
    return (tuple(n for n, _ in inputs), tuple(_stat_key(f) for f in files),
            json.dumps(evaluation, sort_keys=True, default=str), tuple(float(v) for v in up))


def _build(scene_dir, run_dir, asset_dir, inputs, evaluation, up) -> dict:
    scale = dict(NO_SCALE)
    manifest = {}
    if asset_dir is not None and (asset_dir / "manifest.json").is_file():
        manifest = json.loads((asset_dir / "manifest.json").read_text())
        if isinstance(manifest.get("scale"), dict):
            scale.update({k: manifest["scale"].get(k) for k in NO_SCALE})
    # when the asset was baked (the record describes it as made then; also keeps exports reproducible)
    made = (manifest.get("source") or {}).get("baked") or time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return {"format": PARADATA_FORMAT, "made": made,
            "inputs": [describe_image(Path(p), n) for n, p in inputs],
            "capture": capture_stats(scene_dir),
            "software": software_versions(),
            "training": training_record(run_dir),
            "evaluation": evaluation_record(run_dir, evaluation),
            "scale": scale,
            "transforms": transform_chain(scene_dir, scale, up),
            "asset": {"counts": manifest.get("counts"), "bytes": manifest.get("bytes"),
                      "source": manifest.get("source")} if manifest else None}


def paradata_for_asset(asset_dir, evaluation: dict | None = None, up=(0.0, 0.0, 1.0)) -> dict:
    """:func:`build_paradata` of an asset, finding its run and scene from ``manifest.source``
    (where they still exist)."""
    asset_dir = Path(asset_dir)
    src = json.loads((asset_dir / "manifest.json").read_text()).get("source", {})
    run = Path(src["run"]) if src.get("run") and Path(src["run"]).is_dir() else None
    data = Path(src["data"]) if src.get("data") and Path(src["data"]).is_dir() else None
    return build_paradata(scene_dir=data, run_dir=run, asset_dir=asset_dir, evaluation=evaluation, up=up)
