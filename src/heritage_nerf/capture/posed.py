"""Photos that come with their cameras (a ``transforms.json`` from instant-ngp, nerfstudio, ...) ->
the same scene with SfM points: a depth prior for every photo and a box that holds the object.

Such a scene has poses but no points. The trainer then guesses the object's box from the cameras
alone (``data/transforms.estimate_box``), and nothing tells it where the surfaces are: on the
instant-ngp fox that guessed cube cut the fox's head and the free space in front of its faces kept
the snout out of the model (docs/real-captures.md, "The fox's snout and the object cube"). Photo
captures that ``hnerf process`` makes get both from SfM. This does the same for a posed scene,
keeping its cameras exactly as given:

1. the photos are copied at their own size (the given intrinsics are theirs) and the
   ``transforms.json`` with them, every key kept;
2. SfM (``capture/sfm.run_sfm``) runs on downscaled copies of the training photos (the held-out
   ones, by the scene's own split, are kept for evaluation and given to nothing else); its own
   poses serve only to carry its points into the given world, by the similarity (Umeyama) that
   takes its camera centres onto the given ones. A median centre residual above
   :data:`MAX_CENTRE_SHIFT` of the cameras' spread means the photos and the poses disagree: an
   error, nothing written;
3. each photo's track points become its sparse depth (``capture/sparse_depth``) through the
   **given** pose and intrinsics, so an observation's weight measures how well SfM and the given
   camera agree on it;
4. a room's or a forward-facing scene's box is the points' (``capture/normalize.point_box``: the
   2nd-98th percentile box of the points, padded by 10 %, in the given world's axes), unless the
   ``transforms.json`` has an ``aabb`` of its own (the author's decision stands). An object's box
   is left to the trainer's estimate from the cameras (``data/transforms.estimate_box``, grown for
   an object in its surroundings): its points hold the surroundings too, and on the fox their box
   (the walls around it) held the cameras.
"""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
from PIL import Image

from heritage_nerf.capture import sparse_depth
from heritage_nerf.capture.extend import align_to_previous
from heritage_nerf.capture.geometry import w2c_opencv_to_c2w_opengl
from heritage_nerf.capture.images import unique_name
from heritage_nerf.capture.normalize import guess_kind, point_box
from heritage_nerf.capture.options import CaptureError, CaptureOptions
from heritage_nerf.capture.report import CaptureReport, check_health
from heritage_nerf.capture.sfm import SfmImage, pose_pairs, run_sfm
from heritage_nerf.capture.writer import SceneStaging
from heritage_nerf.data import SceneError
from heritage_nerf.data.images import IMAGE_SUFFIXES, find_image
from heritage_nerf.data.transforms import frame_intrinsics, load_transforms

MAX_CENTRE_SHIFT = 0.05
"""Largest median distance (as a share of the cameras' RMS spread about their centroid) between
the given camera centres and SfM's, once aligned, for the points to be trusted in the given world."""


def _key(file_path) -> str:
    """A frame's ``file_path`` as the split lists name it (no ``./``, no suffix)."""
    p = Path(str(file_path)).as_posix().removeprefix("./")
    return p[: -len(Path(p).suffix)] if Path(p).suffix.lower() in {s.lower() for s in IMAGE_SUFFIXES} else p


def _training_photos(jpath: Path) -> set[str]:
    """The ``_key`` of each photo the trainer's ``train`` split reads (data/transforms: the scene's
    ``train_filenames``, or all but every 8th by name): SfM sees only these, so the held-out photos
    stay unseen by anything the model is trained on (their points would be depth for the rest)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # missing images are reported by the capture itself
            scene = load_transforms(jpath, "train", 16)
    except SceneError as e:
        raise CaptureError(f"{jpath} cannot be read as a scene: {e}") from None
    return {_key(f) for f in scene.meta["files"]}


def _copy_beside(root: Path, rel: str, dest: Path) -> None:
    """Copy ``root / rel`` to ``dest / rel`` (a mask or depth map a frame names), refusing paths
    that leave ``root``."""
    target = (dest / rel).resolve()
    if not target.is_relative_to(dest.resolve()) or not (root / rel).is_file():
        raise CaptureError(f"a frame names {rel!r}, which is not a file inside {root}")
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(root / rel, target)


def _intrinsics(top: dict, frame: dict, width: int, height: int, where: str) -> dict:
    """The frame's camera as ``capture/sparse_depth`` wants it (``fl_x .. p2``, ``w``, ``h``), at the
    image file's size, resolved as the trainer resolves it (data/transforms.frame_intrinsics)."""
    try:
        k, dist, _ = frame_intrinsics(top, frame, (height, width), where)
    except SceneError as e:
        raise CaptureError(str(e), ["Write the cameras' intrinsics into it (fl_x, fl_y, cx, cy, w, h)."]) from None
    return {"fl_x": k[0], "fl_y": k[1], "cx": k[2], "cy": k[3], "w": float(width), "h": float(height),
            **dict(zip(("k1", "k2", "p1", "p2"), dist))}


def align_points(sfm_c2w: np.ndarray, given_c2w: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, dict]:
    """SfM points ``[P, 3]`` carried into the given world; ``sfm_c2w``, ``given_c2w``: ``[N, 4, 4]``
    of the same photos (N >= 3). Returns the points and the fit's statistics (``scale``,
    ``median_shift`` and ``max_shift`` of the centres as a share of the given cameras' RMS spread)."""
    keys = [str(i) for i in range(len(sfm_c2w))]  # the fit of photos added to a capture, on the same photos
    norm, moved = align_to_previous(dict(zip(keys, sfm_c2w)), dict(zip(keys, given_c2w)))
    dst = np.asarray(given_c2w, np.float64)[:, :3, 3]
    spread = float(np.sqrt(((dst - dst.mean(0)) ** 2).sum(1).mean())) or 1.0
    return norm.apply_points(points), {"scale": float(norm.scale), "median_shift": moved["median"] / spread,
                                       "max_shift": moved["max"] / spread}


def process_posed(transforms_path: str | Path, out_dir: str | Path, options: CaptureOptions | None = None,
                  progress=None) -> CaptureReport:
    """A posed scene (``transforms.json`` or its folder) -> ``out_dir`` with sparse depth from SfM
    points and, for a room or forward-facing scene, their box (module docstring). Raises
    :class:`CaptureError` and writes nothing when the photos cannot be placed or disagree with
    their poses."""
    options = options or CaptureOptions()
    options.validate()
    src = Path(transforms_path)
    jpath = src / "transforms.json" if src.is_dir() else src
    if not jpath.is_file():
        raise CaptureError(f"{jpath} is not there", ["Pass a transforms.json (or its folder) with --posed."])
    try:
        data = json.loads(jpath.read_text())
        frames_in = list(data["frames"])
    except (ValueError, KeyError, TypeError) as e:
        raise CaptureError(f"{jpath} is not a transforms.json with frames ({e})") from None
    trained = _training_photos(jpath)
    stage = SceneStaging(out_dir, options.overwrite)
    report = CaptureReport("posed", str(jpath), extra=dict(options.extra))
    with stage:
        frames, sfm_images, taken, renamed = [], [], set(), {}
        work = stage.colmap_dir / "images"
        work.mkdir(parents=True)
        with report.step("images"):
            for i, fr in enumerate(frames_in):
                path = find_image(jpath.parent / str(fr.get("file_path", "")))
                if path is None or "transform_matrix" not in fr:
                    report.skipped.append({"file": str(fr.get("file_path")), "reason": "image or pose missing"})
                    continue
                stem = unique_name(path.stem, taken, "")  # one stem per photo: its SfM copy and depth file
                name = stem + path.suffix
                shutil.copyfile(path, stage.images_dir / name)
                renamed[_key(fr["file_path"])] = f"images/{name}"
                for key in ("mask_path", "depth_file_path"):  # files a frame may name besides its photo
                    if fr.get(key):
                        _copy_beside(jpath.parent, str(fr[key]), stage.tmp)
                with Image.open(path) as im:  # as the trainer reads it: no EXIF turn
                    im = im.convert("RGB")
                    cam = _intrinsics(data, fr, im.width, im.height, f"{jpath} frame {i}")
                    scale = min(1.0, options.max_size / max(im.size))
                    small = im.resize((round(im.width * scale), round(im.height * scale)), Image.LANCZOS)
                sname = stem + ".png"
                if _key(fr["file_path"]) in trained:  # a held-out photo informs nothing the model learns
                    small.save(work / sname, compress_level=1)
                    sfm_images.append(SfmImage(sname, small.width, small.height, cam["fl_x"] * scale,
                                               ("given", small.width, small.height)))
                out = {k: v for k, v in fr.items() if k not in ("sparse_depth_path",)}
                out["file_path"] = f"images/{name}"
                frames.append((out, cam, scale, sname))
                if progress:
                    progress("images", i + 1, len(frames_in))
        report.images_in = len(sfm_images)
        report.extra["held_out_not_in_sfm"] = len(frames) - len(sfm_images)
        if len(sfm_images) < 3:
            raise CaptureError(f"{jpath}: only {len(sfm_images)} training frame(s) with an image and a pose; "
                               "SfM needs 3", ["Check the frames' file_path entries."], report)
        by_sfm = {f[3]: j for j, f in enumerate(frames)}  # SfM copy's name -> its frame
        # the given poses say which photos can match: each with its nearest (exhaustive on request)
        matcher = options.matcher or "poses"
        pairs = None
        if matcher == "poses":
            pairs = pose_pairs(np.array([frames[by_sfm[im.name]][0]["transform_matrix"] for im in sfm_images]))
        report.matcher, report.camera_model = matcher, options.camera_model
        res = run_sfm(work, sfm_images, stage.colmap_dir, options, matcher, report, progress, pairs=pairs)
        shutil.rmtree(work)
        report.images_registered, report.points = len(res.names), len(res.points)
        report.mean_reprojection_error = round(res.mean_reprojection_error, 4)
        report.unregistered = res.unregistered
        check_health(report, options.min_registered, options.min_registered_ratio)

        reg = [by_sfm[n] for n in res.names]
        given = np.array([frames[j][0]["transform_matrix"] for j in reg], np.float64)
        with report.step("align"):
            points, fit = align_points(w2c_opencv_to_c2w_opengl(res.w2c), given, res.points)
        report.extra["alignment"] = fit
        if fit["median_shift"] > MAX_CENTRE_SHIFT:
            raise CaptureError(
                f"SfM places the cameras {fit['median_shift']:.1%} of their spread away from the given poses "
                f"(median; at most {MAX_CENTRE_SHIFT:.0%}): the photos and the poses of {jpath} disagree",
                ["Check that each frame's file_path names the photo its transform_matrix belongs to.",
                 "Or process the photos alone: hnerf process --images DIR."], report)

        with report.step("sparse_depth"):
            counts, errors = [], []
            for k, (j, name) in enumerate(zip(reg, res.names)):
                out, cam, scale, _ = frames[j]
                xy, idx = res.observations.get(name, (np.zeros((0, 2)), np.zeros(0, np.int64)))
                samples = sparse_depth.frame_sparse_depth(np.asarray(out["transform_matrix"], np.float64), cam,
                                                          xy / scale, points, idx, res.track_lengths)
                out["sparse_depth_path"] = stage.write_sparse_depth(out["file_path"], samples)
                counts.append(len(samples["depth"]))
                errors.append(samples["error"])
                if progress:
                    progress("depth", k + 1, len(reg))
        report.extra["sparse_depth"] = sparse_depth.summary(counts)
        err = np.concatenate(errors) if errors else np.zeros(0)
        report.extra["given_pose_reprojection_px"] = {"median": float(np.median(err)) if len(err) else None}

        all_c2w = np.array([f[0]["transform_matrix"] for f in frames], np.float64)
        kind = data.get("hnerf_kind") or (guess_kind(all_c2w) if options.kind == "auto" else options.kind)
        report.kind = kind
        transforms = {k: v for k, v in data.items() if k != "frames"}
        transforms["hnerf_kind"] = kind
        if "aabb" in data:
            report.extra["box"] = "the transforms.json's own aabb"
        elif kind == "object":
            report.extra["box"] = "estimated from the cameras by the trainer (data/transforms.estimate_box)"
        else:
            transforms["aabb"] = [[float(v) for v in row] for row in point_box(points, all_c2w, kind)]
            report.extra["box"] = "SfM points"
        for key in ("train_filenames", "val_filenames", "test_filenames"):  # the split, renamed with the photos
            if isinstance(data.get(key), list):
                transforms[key] = [renamed[_key(n)] for n in data[key] if _key(n) in renamed]
        transforms["capture_source"] = "posed"
        transforms["frames"] = [f[0] for f in frames]
        stage.commit(transforms, points, res.colors, report)
    return report
