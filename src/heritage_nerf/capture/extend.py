"""More photos for a capture: register them into the previous scene, in its coordinate frame.

The verdict of a first capture often says "take more photos from there". The new scene must keep
the previous one's world: its annotations, measurements, tours and scale are in the previous
scene's normalised coordinates, and the previous model is the new training's starting point. So:

1. the new photos are registered into the previous reconstruction (capture/sfm.extend_sfm: the
   previous COLMAP database and model continued), or, when that workspace was not kept, all
   photos are reconstructed again;
2. either way COLMAP's bundle adjustment may move the whole model a little (its gauge is free),
   so the new reconstruction is mapped onto the previous frame by the similarity (Umeyama) that
   best carries the previous photos' camera centres to where they were -- the residual, as a
   share of the scene's extent, is the report's ``camera_shift``;
3. the box, the kind and a metric scale set on the previous scene carry over unchanged; photos
   held out before stay held out, and 1 in ``holdout`` of the new ones is held out too.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
from PIL import Image

from heritage_nerf.capture.geometry import umeyama, w2c_opencv_to_c2w_opengl
from heritage_nerf.capture.images import load_folder, unique_name
from heritage_nerf.capture.normalize import Normalization
from heritage_nerf.capture.options import CaptureError, CaptureOptions
from heritage_nerf.capture.report import CaptureReport, check_health
from heritage_nerf.capture.sfm import SfmImage, extend_sfm, run_sfm
from heritage_nerf.capture.writer import SceneStaging, holdout_split, make_transforms

# what a previous scene is read from
TRANSFORMS = "transforms.json"


def _previous(scene: Path) -> dict:
    path = scene / TRANSFORMS
    if not path.is_file():
        raise CaptureError(f"{scene} is not a scene (no {TRANSFORMS})",
                           ["Pass the folder `hnerf process` wrote for the first photos."])
    d = json.loads(path.read_text())
    if d.get("capture_source") not in ("images", "video"):
        raise CaptureError(f"{scene} was not made from photos by SfM (source {d.get('capture_source')!r}): "
                           "photos can only be added to a photo or video capture",
                           ["Process all the photos together with hnerf process --images."])
    if not d.get("normalization") or len(d.get("frames") or []) < 3:
        raise CaptureError(f"{scene}: its {TRANSFORMS} has no normalisation or fewer than 3 frames")
    return d


def _frame_c2w(d: dict) -> dict[str, np.ndarray]:
    return {Path(f["file_path"]).name: np.asarray(f["transform_matrix"], np.float64) for f in d["frames"]}


def scene_extent(aabb: np.ndarray, centres: np.ndarray) -> float:
    """Diagonal of the box holding the scene's box ``aabb [2, 3]`` and camera centres ``[N, 3]``."""
    pts = np.concatenate([np.asarray(aabb, np.float64).reshape(2, 3), np.asarray(centres).reshape(-1, 3)])
    return float(np.linalg.norm(pts.max(0) - pts.min(0)))


def align_to_previous(c2w_new: dict[str, np.ndarray], c2w_old: dict[str, np.ndarray]) -> tuple[Normalization, dict]:
    """The similarity taking the new reconstruction (``name -> [4, 4]`` c2w, COLMAP world, OpenGL
    axes) onto the previous scene's normalised frame (``name -> [4, 4]``), fitted to the centres
    of the photos in both; returns it as a :class:`Normalization` and the shift statistics
    (``median``, ``max`` distance of those centres from where they were, normalised units)."""
    common = sorted(set(c2w_new) & set(c2w_old))
    if len(common) < 3:
        raise CaptureError(f"only {len(common)} of the previous photos were registered again; at least 3 are "
                           "needed to keep the previous coordinate frame",
                           ["Add photos that overlap the first ones (the same parts of the object)."])
    src = np.stack([c2w_new[n][:3, 3] for n in common])
    dst = np.stack([c2w_old[n][:3, 3] for n in common])
    s, r, t = umeyama(src, dst)
    norm = Normalization(scale=s, rotation=r, translation=t / s)
    moved = np.linalg.norm(norm.apply_points(src) - dst, axis=1)
    return norm, {"photos": len(common), "median": float(np.median(moved)), "max": float(moved.max())}


def add_images(scene_dir: str | Path, src_dir: str | Path, out_dir: str | Path, options: CaptureOptions | None = None,
               progress=None, prefix: str = "") -> CaptureReport:
    """Photos in ``src_dir`` added to the previous scene ``scene_dir`` -> a new scene ``out_dir``
    (see the module docstring); ``prefix`` is put before the new images' names (the platform
    numbers them after the previous ones)."""
    options = options or CaptureOptions()
    options.validate()
    scene, src = Path(scene_dir), Path(src_dir)
    prev = _previous(scene)
    if not src.is_dir():
        raise CaptureError(f"{src} is not a folder", ["Pass the folder that holds the new photos."])
    stage = SceneStaging(out_dir, options.overwrite)
    report = CaptureReport("images", str(src), extra=dict(options.extra))
    with report.step("images"):
        loaded, skipped = load_folder(src, options.max_size, progress)
    report.skipped = skipped
    if not loaded:
        raise CaptureError(f"no usable new photo in {src}", ["Add JPEG or PNG photos."], report)
    old_c2w = _frame_c2w(prev)
    matcher = options.matcher or ("sequential" if prev.get("capture_source") == "video" else "exhaustive")
    with stage:
        sfm_images, taken = [], set()
        for f in prev["frames"]:  # the previous photos as they were written (same names, same size)
            name = Path(f["file_path"]).name
            with Image.open(scene / f["file_path"]) as im:
                im.load()
                stage.write_image(name, im)
                sfm_images.append(SfmImage(name, im.width, im.height, float(f.get("fl_x") or prev["fl_x"]),
                                           ("previous", im.width, im.height)))
            taken.add(name)
        previous = [im.name for im in sfm_images]
        sizes = {(im.width, im.height) for im in sfm_images}
        for im in loaded:
            name = unique_name(prefix + Path(im.name).stem, taken)  # (adds it to taken)
            stage.write_image(name, im.image)
            # the same camera as the previous photos when the size matches (more photos, same phone)
            size = (im.image.width, im.image.height)
            dev = ("previous", *size) if size in sizes else im.device
            sfm_images.append(SfmImage(name, im.image.width, im.image.height, im.focal_px, dev))
        report.matcher, report.camera_model, report.images_in = matcher, options.camera_model, len(sfm_images)
        try:
            res = extend_sfm(stage.images_dir, sfm_images, previous, stage.colmap_dir, scene / "colmap", options,
                             matcher, report, progress)
            report.extra["registration"] = "into the previous reconstruction"
        except CaptureError as e:
            if "no database" not in str(e):
                raise
            shutil.rmtree(stage.colmap_dir, ignore_errors=True)
            res = run_sfm(stage.images_dir, sfm_images, stage.colmap_dir, options, matcher, report, progress)
            report.extra["registration"] = "all photos again (the previous COLMAP workspace was not kept)"
        report.images_registered = len(res.names)
        report.mean_reprojection_error = round(res.mean_reprojection_error, 4)
        report.points = len(res.points)
        report.unregistered = res.unregistered
        check_health(report, options.min_registered, options.min_registered_ratio)
        with report.step("normalise"):
            c2w = w2c_opencv_to_c2w_opengl(res.w2c)
            norm, shift = align_to_previous(dict(zip(res.names, c2w)), old_c2w)
            c2w_n = norm.apply_c2w(c2w)
            aabb = np.asarray(prev["aabb"], np.float64)
            extent = scene_extent(aabb, np.stack([m[:3, 3] for m in old_c2w.values()]))
            report.kind = prev.get("hnerf_kind", "object")
            for name in res.unregistered:
                stage.remove_image(name)
            frames = [{"file_path": f"images/{n}", "transform_matrix": _nested(m)} for n, m in zip(res.names, c2w_n)]
            cameras = [res.cameras[c] for c in res.camera_of]
            points_n = norm.apply_points(res.points)
        new_names = [n for n in res.names if n not in set(previous)]
        report.extra["extended"] = {
            "from": str(scene), "previous_images": len(previous), "added": len(loaded),
            "added_registered": len(new_names),
            "previous_registered_again": sum(1 for n in res.names if n in set(previous)),
            "camera_shift": {"photos": shift["photos"], "median_of_extent": shift["median"] / extent,
                             "max_of_extent": shift["max"] / extent}}
        with report.step("sparse_depth"):
            from heritage_nerf.capture.pipeline import _write_sparse_depth

            _write_sparse_depth(stage, res, frames, cameras, c2w_n, points_n, report, progress)
        split = _split(prev, frames, set(previous), options, report)
        units = (prev.get("normalization") or {}).get("source_units", "arbitrary (SfM, no metric scale)")
        transforms = make_transforms(frames, cameras, report.kind, aabb, norm.to_json(units), report.source,
                                     split=split)
        if prev.get("scale"):  # a scale set on the previous scene holds in the same frame
            transforms["scale"] = prev["scale"]
        report.extra["scale"] = prev.get("scale") or {"method": "none", "note": "unscaled: set a known length "
                                                       "with hnerf scale"}
        stage.commit(transforms, points_n, res.colors, report)
    return report


def _split(prev: dict, frames: list[dict], previous: set[str], options: CaptureOptions,
           report: CaptureReport) -> tuple[list[str], list[str]]:
    """Held out: the previous scene's held-out photos and 1 in ``options.holdout`` of the new ones."""
    paths = [f["file_path"] for f in frames]
    old_test = {Path(p).name for p in prev.get("test_filenames") or []}
    trained_on = bool(options.train_on_all)
    new = [p for p in paths if Path(p).name not in previous]
    _, new_test = holdout_split(new, options.holdout if len(new) >= 2 else 0)
    test = sorted([p for p in paths if Path(p).name in old_test] + new_test)
    train = sorted(paths) if trained_on else [p for p in sorted(paths) if p not in set(test)]
    report.extra["held_out"] = {"every": options.holdout, "images": [Path(p).name for p in test],
                                "trained_on": trained_on or not test}
    return train, test


def _nested(m: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.asarray(m)]
