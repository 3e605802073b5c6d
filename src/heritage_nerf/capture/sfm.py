"""Structure from motion with pycolmap: SIFT features, matching, incremental mapping, largest model.

Features are extracted one image at a time and pairs are matched in chunks, so each step can report
progress; intrinsics are shared by giving every image of one device the camera of the first
(``ImageReaderOptions.existing_camera_id``). Matching pairs are listed here (all pairs, or
neighbours plus a loop closure) and handed to ``pycolmap.match_image_pairs``.

Note: pycolmap's extension exports its own zlib symbols; importing it before the system zlib is
loaded corrupts Pillow's PNG encoder (heap corruption in ``ImagingZipEncode``). ``import zlib`` here,
before pycolmap, prevents that.
"""

from __future__ import annotations

import shutil
import zlib  # noqa: F401  (must be loaded before pycolmap; see the module docstring)
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image  # noqa: F401  (Pillow's codecs too, for the same reason)

from heritage_nerf.capture.geometry import camera_intrinsics, camera_params_string
from heritage_nerf.capture.options import CaptureError, CaptureOptions

SEQUENTIAL_OVERLAP = 10  # neighbours matched on each side in sequential mode
LOOP_CLOSURE = 5  # first/last frames matched against each other in sequential mode
MATCH_CHUNKS = 20  # matching is split into about this many calls (one progress tick each)
WEAK_MIN_POINTS = 15  # a registered image seen by fewer 3D points than this is not trusted ...
WEAK_RATIO = 0.1  # ... nor one seen by fewer than this share of the median image's points


@dataclass
class SfmImage:
    """An image for SfM: its file name in ``images_dir``, focal prior (px) and device key."""

    name: str
    width: int
    height: int
    focal_px: float | None = None
    device: tuple = ()


@dataclass
class SfmResult:
    """The largest model COLMAP made.

    Attributes:
        names: registered image names, in input order.
        w2c: ``[N, 3, 4]`` world-to-camera, OpenCV axes, COLMAP world.
        camera_of: camera id of each registered image.
        cameras: camera id -> intrinsics dict (see :func:`geometry.camera_intrinsics`).
        points / colors / errors: ``[P, 3]`` float64, ``[P, 3]`` uint8, ``[P]`` px.
        mean_reprojection_error: pixels.
        num_models: models the mapper made.
        unregistered: input names not in the model, or left out as weak.
        model_dir: where the kept model is written (COLMAP binary; weak images are still in it).
        weak: registered by COLMAP but seen by too few points to trust (see :func:`weak_images`).
        track_lengths: ``[P]`` int, how many images observe each point.
        observations: name -> ``(xy [M, 2] float64, point_index [M] int64)`` for each registered
            image: its keypoints that have a 3D point (COLMAP pixels: the top-left pixel's centre is
            ``(0.5, 0.5)``) and the row of that point in ``points``.
    """

    names: list[str]
    w2c: np.ndarray
    camera_of: list[int]
    cameras: dict[int, dict]
    points: np.ndarray
    colors: np.ndarray
    errors: np.ndarray
    mean_reprojection_error: float
    num_models: int
    unregistered: list[str]
    model_dir: Path
    weak: list[str] = field(default_factory=list)
    track_lengths: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    observations: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)


def _pycolmap(options: CaptureOptions):
    import pycolmap

    pycolmap.logging.minloglevel = 0 if options.verbose else 3  # our messages say what failed
    pycolmap.set_random_seed(options.seed)
    return pycolmap


def _device(pycolmap, name: str):
    if name == "cuda" and not pycolmap.has_cuda:
        raise CaptureError("--device cuda: this pycolmap was built without CUDA", ["Use --device cpu or auto."])
    return {"auto": pycolmap.Device.auto, "cpu": pycolmap.Device.cpu, "cuda": pycolmap.Device.cuda}[name]


def camera_groups(images: list[SfmImage], sharing: str) -> list[list[int]]:
    """Indices of ``images`` that share intrinsics: all, each alone, or by device key (``"auto"``)."""
    if sharing == "single":
        return [list(range(len(images)))]
    if sharing == "per_image":
        return [[i] for i in range(len(images))]
    groups: dict[tuple, list[int]] = {}
    for i, im in enumerate(images):
        groups.setdefault(tuple(im.device) or (im.width, im.height), []).append(i)
    return list(groups.values())


def image_pairs(n: int, matcher: str, overlap: int = SEQUENTIAL_OVERLAP,
                loop: int = LOOP_CLOSURE) -> list[tuple[int, int]]:
    """Pairs ``(i, j)``, ``i < j``, to match among ``n`` images.

    ``exhaustive``: all ``n (n-1) / 2`` pairs. ``sequential``: ``j - i <= overlap``, plus
    ``j - i = 2^k`` (quadratic overlap, helps bridge a blurred stretch), plus every pair between the
    first and last ``loop`` images (closes an orbit).
    """
    if matcher == "exhaustive":
        return [(i, j) for i in range(n) for j in range(i + 1, n)]
    pairs = set()
    for i in range(n):
        for j in range(i + 1, min(n, i + overlap + 1)):
            pairs.add((i, j))
        k = 1
        while i + 2**k < n and 2**k <= 8 * overlap:
            pairs.add((i, i + 2**k))
            k += 1
    for i in range(min(loop, n)):
        for j in range(max(0, n - loop), n):
            if i < j:
                pairs.add((i, j))
    return sorted(pairs)


POSE_NEIGHBOURS = 12
"""Photos with given poses: each is matched against this many nearest others (:func:`pose_pairs`)."""


def pose_pairs(c2w: np.ndarray, neighbours: int = POSE_NEIGHBOURS) -> list[tuple[int, int]]:
    """Pairs ``(i, j)``, ``i < j``, of photos whose given cameras ``c2w [n, 4, 4]`` (OpenGL: the
    camera looks down -z) are near each other, each photo with its ``neighbours`` nearest.

    Nearness is ``|o_i - o_j| / spread + (1 - cos angle(axis_i, axis_j))``, ``spread`` the RMS
    distance of the centres from their mean: cameras side by side looking the same way see the
    same things (forward-facing captures: the distance decides), and around an object the angle
    separates the near side from the far one. On the instant-ngp fox (one thread): all 1,225 pairs
    of its 50 photos took 359 s to match; its 43 training photos by pose, 307 pairs of 903, 96 s,
    every photo registered.
    """
    c2w = np.asarray(c2w, np.float64)
    n = len(c2w)
    if n <= neighbours + 1:
        return [(i, j) for i in range(n) for j in range(i + 1, n)]
    o = c2w[:, :3, 3]
    fwd = -c2w[:, :3, 2] / np.linalg.norm(c2w[:, :3, 2], axis=1, keepdims=True)
    spread = max(float(np.sqrt(((o - o.mean(0)) ** 2).sum(1).mean())), 1e-12)
    score = np.linalg.norm(o[:, None] - o[None], axis=-1) / spread + (1 - fwd @ fwd.T)
    np.fill_diagonal(score, np.inf)
    pairs = set()
    for i in range(n):
        for j in np.argsort(score[i], kind="stable")[:neighbours]:
            pairs.add((min(i, int(j)), max(i, int(j))))
    return sorted(pairs)


def extract(pycolmap, db: Path, images_dir: Path, images: list[SfmImage], options: CaptureOptions,
            progress=None, existing: dict[tuple, int] | None = None) -> int:
    """SIFT features of every image into ``db``; returns the number of cameras made.

    ``existing``: device key -> camera id already in ``db`` (photos added to a reconstruction:
    a group of the same device joins that camera instead of making its own)."""
    ext = pycolmap.FeatureExtractionOptions()
    ext.num_threads = options.threads()
    ext.sift.max_num_features = options.max_features
    device = _device(pycolmap, options.device)
    groups = camera_groups(images, options.camera_sharing)
    done = 0
    for group in groups:
        camera_id = (existing or {}).get(images[group[0]].device, -1)
        for i in group:
            im = images[i]
            ro = pycolmap.ImageReaderOptions()
            ro.camera_model = options.camera_model
            if im.focal_px:
                ro.camera_params = camera_params_string(options.camera_model, im.focal_px, im.width, im.height)
            ro.existing_camera_id = camera_id
            pycolmap.extract_features(
                db, images_dir, image_names=[im.name], camera_mode=pycolmap.CameraMode.SINGLE,
                reader_options=ro, extraction_options=ext, device=device,
            )
            if camera_id < 0:
                database = pycolmap.Database.open(str(db))
                try:
                    camera_id = database.read_image_with_name(im.name).camera_id
                finally:
                    database.close()
            done += 1
            if progress:
                progress("features", done, len(images))
    return len(groups)


def match(pycolmap, db: Path, work: Path, names: list[str], matcher: str, options: CaptureOptions,
          progress=None, pairs: list[tuple[int, int]] | None = None) -> int:
    """Match and geometrically verify the pairs of :func:`image_pairs` (or ``pairs``, indices into
    ``names``); returns the number of pairs."""
    pairs = image_pairs(len(names), matcher) if pairs is None else pairs
    mo = pycolmap.FeatureMatchingOptions()
    mo.num_threads = options.threads()
    device = _device(pycolmap, options.device)
    size = max(1, -(-len(pairs) // MATCH_CHUNKS))
    pair_file = work / "pairs.txt"
    for start in range(0, len(pairs), size):
        chunk = pairs[start : start + size]
        pair_file.write_text("".join(f"{names[i]} {names[j]}\n" for i, j in chunk))
        po = pycolmap.ImportedPairingOptions()
        po.match_list_path = pair_file
        pycolmap.match_image_pairs(db, matching_options=mo, pairing_options=po, device=device)
        if progress:
            progress("matching", min(len(pairs), start + size), len(pairs))
    pair_file.unlink(missing_ok=True)
    return len(pairs)


def map_images(pycolmap, db: Path, images_dir: Path, work: Path, names: list[str], options: CaptureOptions,
               progress=None, input_path: Path | None = None):
    """Incremental mapping; returns ``(largest reconstruction or None, number of models)``.
    ``input_path``: a reconstruction to continue (its images stay, new ones are registered into it)."""
    opts = pycolmap.IncrementalPipelineOptions()
    opts.num_threads = options.threads()
    opts.random_seed = options.seed
    opts.min_model_size = 3
    out = work / "sparse"
    out.mkdir(parents=True, exist_ok=True)
    count = [0]

    def tick():
        count[0] += 1
        if progress:
            progress("mapping", min(count[0], len(names)), len(names))

    extra = {"input_path": str(input_path)} if input_path is not None else {}
    models = pycolmap.incremental_mapping(db, images_dir, out, options=opts, next_image_callback=tick, **extra)
    if not models:
        return None, 0
    best_key = max(models, key=lambda k: (models[k].num_reg_images(), models[k].num_points3D()))
    best = models[best_key]
    shutil.rmtree(out)
    (out / "0").mkdir(parents=True)
    best.write(out / "0")
    if progress:
        progress("mapping", len(names), len(names))
    return best, len(models)


def run_sfm(images_dir: Path, images: list[SfmImage], work: Path, options: CaptureOptions, matcher: str,
            report=None, progress=None, pairs: list[tuple[int, int]] | None = None) -> SfmResult:
    """Features, matching and mapping of ``images`` (files in ``images_dir``); workspace in ``work``.

    ``pairs``: the image pairs to match (indices into ``images``; :func:`pose_pairs`), instead of
    those ``matcher`` names.

    Raises :class:`CaptureError` when no model could be made. ``report``: a CaptureReport whose
    ``step`` timer and counters are filled in.
    """
    pycolmap = _pycolmap(options)
    work.mkdir(parents=True, exist_ok=True)
    db = work / "database.db"
    names = [im.name for im in images]
    timer = report.step if report is not None else _no_timer
    with timer("features"):
        n_cameras = extract(pycolmap, db, images_dir, images, options, progress)
    with timer("matching"):
        n_pairs = match(pycolmap, db, work, names, matcher, options, progress, pairs=pairs)
    if report is not None:
        report.extra["pairs_matched"] = n_pairs
    with timer("mapping"):
        rec, n_models = map_images(pycolmap, db, images_dir, work, names, options, progress)
    if report is not None:
        report.cameras, report.models = n_cameras, n_models
    if not options.keep_database:
        db.unlink(missing_ok=True)
    if rec is None or rec.num_reg_images() == 0:
        from heritage_nerf.capture.report import ADVICE_BLUR, ADVICE_OVERLAP, ADVICE_TEXTURE

        advice = [ADVICE_OVERLAP, ADVICE_BLUR, ADVICE_TEXTURE]
        raise CaptureError(
            f"SfM could not relate the {len(images)} images to each other (no model); no scene was written",
            advice, report,
        )
    return _result(rec, names, n_models, work / "sparse" / "0")


def extend_sfm(images_dir: Path, images: list[SfmImage], previous: list[str], work: Path, old_colmap: Path,
               options: CaptureOptions, matcher: str, report=None, progress=None) -> SfmResult:
    """Register new images into a previous reconstruction (``old_colmap``: its ``database.db`` and
    ``sparse/0``); ``images`` are all of them, ``previous`` the names already in it.

    The new images' features join the previous database (a new image of a device the previous
    ones came from -- same size -- shares their camera), only pairs with a new image are
    matched, and COLMAP's mapper continues the previous model. Raises :class:`CaptureError`
    when the previous workspace is incomplete (the caller then runs :func:`run_sfm` on all).
    """
    db_old, model_old = old_colmap / "database.db", old_colmap / "sparse" / "0"
    if not db_old.is_file() or not (model_old / "images.bin").is_file():
        raise CaptureError(f"{old_colmap} has no database and model to continue")
    pycolmap = _pycolmap(options)
    work.mkdir(parents=True, exist_ok=True)
    db = work / "database.db"
    shutil.copyfile(db_old, db)
    seed = work / "previous"
    shutil.copytree(model_old, seed)
    prev = set(previous)
    new = [im for im in images if im.name not in prev]
    names = [im.name for im in images]
    database = pycolmap.Database.open(str(db))
    try:
        known = {im.name for im in database.read_all_images()}
        if not prev <= known:
            raise CaptureError(f"{old_colmap}: the previous database lacks {len(prev - known)} of its images")
        cams = {c.camera_id: (c.width, c.height) for c in database.read_all_cameras()}
        by_size = {}
        for im in database.read_all_images():
            if im.name in prev:
                by_size.setdefault(cams[im.camera_id], im.camera_id)
    finally:
        database.close()
    existing = {im.device: by_size[(im.width, im.height)] for im in new if (im.width, im.height) in by_size}
    timer = report.step if report is not None else _no_timer
    with timer("features"):
        n_cameras = extract(pycolmap, db, images_dir, new, options, progress, existing=existing)
    index = {n: i for i, n in enumerate(names)}
    fresh = {index[im.name] for im in new}
    pairs = [(i, j) for i, j in image_pairs(len(names), matcher) if i in fresh or j in fresh]
    with timer("matching"):
        match(pycolmap, db, work, names, matcher, options, progress, pairs=pairs)
    with timer("mapping"):
        rec, n_models = map_images(pycolmap, db, images_dir, work, names, options, progress, input_path=seed)
    shutil.rmtree(seed, ignore_errors=True)
    if report is not None:
        report.cameras, report.models = n_cameras, n_models
    if not options.keep_database:
        db.unlink(missing_ok=True)
    if rec is None or rec.num_reg_images() == 0:
        raise CaptureError("COLMAP could not continue the previous reconstruction with the new photos")
    return _result(rec, names, n_models, work / "sparse" / "0")


def weak_images(counts: dict[str, int]) -> list[str]:
    """Registered images seen by too few 3D points to trust: fewer than ``max(WEAK_MIN_POINTS,
    WEAK_RATIO * median)``. Such a pose usually comes from a repetitive texture (wallpaper, tiles)
    and is wrong; it is left out of the scene and reported."""
    if len(counts) < 3:
        return []
    limit = max(WEAK_MIN_POINTS, WEAK_RATIO * float(np.median(list(counts.values()))))
    return [n for n, c in counts.items() if c < limit]


def _result(rec, names: list[str], n_models: int, model_dir: Path) -> SfmResult:
    by_name = {img.name: img for img in rec.images.values() if img.has_pose}
    weak = set(weak_images({n: int(im.num_points3D) for n, im in by_name.items()}))
    reg = [n for n in names if n in by_name and n not in weak]
    w2c = np.array([np.asarray(by_name[n].cam_from_world().matrix(), np.float64) for n in reg]).reshape(-1, 3, 4)
    camera_of = [int(by_name[n].camera_id) for n in reg]
    cameras = {}
    for cid in sorted(set(camera_of)):
        cam = rec.cameras[cid]
        cameras[cid] = camera_intrinsics(cam.model.name, cam.params, cam.width, cam.height)
    items = list(rec.points3D.items())
    pts = [p for _, p in items]
    points = np.array([p.xyz for p in pts], np.float64).reshape(-1, 3)
    colors = np.array([p.color for p in pts], np.uint8).reshape(-1, 3)
    errors = np.array([p.error for p in pts], np.float64)
    tracks = np.array([p.track.length() for p in pts], np.int64)
    row = {pid: i for i, (pid, _) in enumerate(items)}
    observations = {n: _observations(by_name[n], row) for n in reg}
    return SfmResult(
        names=reg, w2c=w2c, camera_of=camera_of, cameras=cameras, points=points, colors=colors,
        errors=errors, mean_reprojection_error=float(rec.compute_mean_reprojection_error()),
        num_models=n_models, unregistered=[n for n in names if n not in reg], model_dir=model_dir,
        weak=sorted(weak), track_lengths=tracks, observations=observations,
    )


def _observations(image, row: dict[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``(xy [M, 2], point_index [M])`` of the keypoints of ``image`` that see a 3D point."""
    obs = [(p.xy, row[p.point3D_id]) for p in image.get_observation_points2D() if p.point3D_id in row]
    xy = np.array([o[0] for o in obs], np.float64).reshape(-1, 2)
    return xy, np.array([o[1] for o in obs], np.int64)


class _no_timer:
    def __init__(self, name):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False
