"""Bake a training run into an asset directory -- the one module of bake/ that writes files.

:func:`bake_run` loads the run, finds the visible quads (bake/visibility), evaluates their texel
patches (bake/textures), lays them out in pages (bake/atlas) and encodes every file in memory
(bake/mesh, bake/mlp, PNG, bake/manifest). Only then are the files written, into a temporary
directory ``ASSET_DIR.tmp-XXXX`` next to the target, which is renamed into place at the end:
an asset directory is complete or absent. Any error removes the temporary directory (and any
parent directories this call created).
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from heritage_nerf.bake import atlas, evidence
from heritage_nerf.bake import manifest as mf
from heritage_nerf.bake.mesh import mesh_bytes
from heritage_nerf.bake.mlp import mlp_bytes, mlp_layout
from heritage_nerf.bake.prune import MIN_COMPONENT
from heritage_nerf.bake.textures import bake_patches, pack_features, rgba_png
from heritage_nerf.bake.visibility import find_visible, sphere_cameras
from heritage_nerf.files import write_atomic
from heritage_nerf.functional import quads

DEFAULT_EXTRA_VIEWS = 128


class BakeError(ValueError):
    """The run cannot be baked as asked (no checkpoint, output not writable, nothing visible)."""


@dataclass
class BakeReport:
    """What :func:`bake_run` did."""

    out: Path
    counts: dict
    """``manifest.counts`` (docs/asset-format.md): ``candidates``, ``hit``, ``first_opaque``,
    ``extra_only``, ``pruned_unseen`` / ``pruned_small`` (quads each pruning rule removed, and
    ``*_components``), ``kept`` quads, ``occupied_texels``, ``views``, ``rays``, ``rays_full``,
    ``stride``..."""
    pages: int
    bytes: dict
    """``{file name: size}`` of every file, the manifest included."""
    seconds: float
    timings: dict = field(default_factory=dict)
    """Seconds of each phase: ``visibility``, ``textures``, ``encode``, ``write``."""
    notes: list[str] = field(default_factory=list)
    visibility: dict = field(default_factory=dict)
    """Seconds inside the visibility phase (``pilot``, ``trace``, ``prune``; bake/visibility) and
    ``strides``, the lattice stride of each camera."""
    cpu: dict = field(default_factory=dict)
    """CPU seconds of each phase (this process, all threads), the keys of ``timings``: on a
    machine shared with other work, the measure of the bake's own cost."""

    @property
    def total_mb(self) -> float:
        return sum(self.bytes.values()) / 1e6


def bake_run(run_dir, out_dir, patch: int | None = None, page: int = 4096, progress=None, *,
             data=None, extra_views: int | None = None, device: str = "auto",
             force: bool = False, min_component: int | None = None,
             full_visibility: bool = False) -> BakeReport:
    """Bake the run in ``run_dir`` into the asset directory ``out_dir``.

    Args:
        run_dir: a training run directory with a checkpoint.
        out_dir: asset directory to create; must not exist or be empty (unless ``force``).
        patch: texels per quad side (default: the one the run's last training stage was
            quantised for, ``FeatureMesh.patch``: ``model.patch`` or what training/texels chose
            from the photos -- another value no longer matches the trained model exactly).
        page: largest atlas page side, texels.
        progress: optional ``progress(phase, done, total)``, phases in order ``visibility``
            (rays traced of the total), ``textures`` (quads) and ``write`` (files encoded and
            written; encoding a page's PNGs is most of it), several times a second.
        data: scene directory for the training cameras (default: the run's).
        extra_views: cameras on a sphere around object scenes (default 128; 0 = none; other
            scene kinds never get them).
        device: ``auto`` / ``cpu`` / ``cuda``.
        force: replace an existing non-empty ``out_dir``.
        min_component: smallest connected piece of quads kept (bake/prune; 0 = keep all).
            Default: ``MIN_COMPONENT`` for bounded objects (the extra cameras around them find
            pieces no photo backs), 0 for spaces traced along whole rays, whose asset is what the
            model shows (a real-scene fox: 22.00 dB held out keeping all, 21.97 at 8, which
            drops 8 % of the quads the model shows the training cameras).
        full_visibility: trace every sub-pixel of every camera instead of the per-view lattice
            (bake/sampling), the slow reference.
    Raises: :class:`BakeError` (and ``SceneError`` for an unreadable scene); nothing is left behind.
    """
    from heritage_nerf.data import load_scene
    from heritage_nerf.models.views import scene_camera
    from heritage_nerf.training.run import RunError, load_model

    t_start = time.monotonic()
    out = Path(out_dir)
    try:
        model, info, meta, extra = load_model(run_dir, device)
    except RunError as e:
        raise BakeError(str(e)) from None
    cfg = info.config
    patch = int(patch or model.patch)
    notes = []
    if patch != model.patch and cfg.quantize_final:
        notes.append(f"patch {patch} differs from the trained {model.patch}: the asset will not match "
                     "the quantisation-aware model exactly")
    try:
        atlas.plan_pages(1, patch, page)  # argument errors before any work
    except ValueError as e:
        raise BakeError(str(e)) from None
    _check_target(out, force)
    tmp, made = _make_temp(out)
    try:
        scene = load_scene(data or info.data, "train", info.downscale)
        timings, cpu = {}, {}
        t0, c0 = time.monotonic(), time.process_time()
        cams = [scene_camera(scene, i) for i in range(scene.num_images)]
        if min_component is None:
            min_component = MIN_COMPONENT if model.space.bounded else 0
        n_extra = (DEFAULT_EXTRA_VIEWS if extra_views is None else extra_views) if model.space.bounded else 0
        extra_cams = []
        if n_extra:
            centre = model.centre.cpu()
            radius = statistics.median(float((c.c2w[:3, 3] - centre).norm()) for c in cams)
            extra_cams = sphere_cameras(centre, radius, cams[0], n_extra)
        vis = find_visible(model, cams, cfg.supersample, extra=extra_cams, min_component=min_component,
                           full=full_visibility,
                           progress=(lambda d, n: progress("visibility", d, n)) if progress else None)
        timings["visibility"], cpu["visibility"] = time.monotonic() - t0, time.process_time() - c0
        if vis.kept.numel() == 0:
            raise BakeError(f"nothing to bake: no ray from the {vis.views} baking cameras hits an opaque "
                            f"quad of {run_dir} (is the run trained?)")
        t0, c0 = time.monotonic(), time.process_time()
        occ, feats = bake_patches(model, vis.kept, patch,
                                  progress=(lambda d, n: progress("textures", d, n)) if progress else None)
        kept = vis.kept.to(model.table.device)
        with torch.no_grad():
            corners = model.to_world(model.vertices_of(quads.quad_corner_cells(kept, model.res)))
        corners = corners.cpu().double().numpy()
        seen_by, px_per_unit = vis.seen_by.numpy(), vis.px_per_unit.numpy()
        n_sky = 0
        if model.sky is not None:
            # the sky closes every ray: its faces bake as opaque quads after the mesh's (no photo
            # measured them: evidence 0, so the measuring tool never picks them)
            sky_corners, occ_s, feats_s = sky_quads(model.sky, patch)
            n_sky = len(sky_corners)
            corners = np.concatenate([corners, sky_corners])
            occ, feats = torch.cat([occ, occ_s]), torch.cat([feats, feats_s])
            seen_by = np.concatenate([seen_by, np.zeros(n_sky, seen_by.dtype)])
            px_per_unit = np.concatenate([px_per_unit, np.zeros(n_sky, px_per_unit.dtype)])
        timings["textures"], cpu["textures"] = time.monotonic() - t0, time.process_time() - c0
        t0, c0 = time.monotonic(), time.process_time()
        plan = atlas.plan_groups([len(corners) - n_sky, n_sky], patch, page)
        n_pages = len(plan)
        # write progress: 3 files encoded per page, then every file written
        n_write = 3 * n_pages + 4 * n_pages + 2  # then mesh, feat0, feat1, evidence per page, mlp, manifest
        wprog = (lambda d: progress("write", d, n_write)) if progress else None
        files, pages = encode_pages(corners, occ, feats, patch, page, progress=wprog, plan=plan)
        for pg, entry in zip(plan, pages):
            if pg.first >= len(corners) - n_sky:
                entry["sky"] = True  # the viewer hides it when it looks from outside the sky
        files.update(evidence.encode(plan, seen_by, px_per_unit))
        files[mf.MLP_FILE] = mlp_bytes(model.colour_mlp, len(pages))
        timings["encode"], cpu["encode"] = time.monotonic() - t0, time.process_time() - c0
        bg = scene.background if scene.background is not None else extra["background"]
        if model.sky is not None:  # never seen behind the sky: what a viewer shows where it hides it
            from heritage_nerf.models.sky import mean_colour

            bg = mean_colour(model.sky, model.colour_mlp).cpu()
        pr = vis.pruned
        counts = {"candidates": vis.candidates, "hit": vis.hit, "first_opaque": vis.first_opaque,
                  "extra_only": vis.extra_only, "pruned_occluding": vis.occluding, "pruned_unseen": pr.unseen_quads,
                  "pruned_unseen_components": pr.unseen_components, "pruned_small": pr.small_quads,
                  "pruned_small_components": pr.small_components, "min_component": int(min_component),
                  "components": pr.components, "kept": int(kept.shape[0]) + n_sky, "sky": n_sky,
                  "triangles": 2 * (int(kept.shape[0]) + n_sky), "occupied_texels": int(occ.sum()),
                  "views": vis.views, "extra_views": n_extra, "rays": vis.rays, "rays_full": vis.rays_full,
                  "stride": _spread(vis.strides), "overflow_rays": vis.overflow}
        source = {"run": str(Path(run_dir).resolve()), "step": int(meta.get("step", 0)),
                  "stage": meta.get("stage"), "finished": meta.get("finished"), "preset": info.preset,
                  "data": str(Path(data).resolve()) if data else info.data, "downscale": info.downscale,
                  "trained_patch": model.patch, "quantize_final": cfg.quantize_final,
                  "baked": time.strftime("%Y-%m-%dT%H:%M:%S")}
        man = mf.build_manifest(pages=pages, grid=model.res, scene_box=scene.scene_box.tolist(),
                                centre=model.centre.tolist(), half=float(model.half_size), patch=patch,
                                mlp=mlp_layout(model.colour_mlp), background=torch.as_tensor(bg).tolist(),
                                supersample=cfg.supersample, counts=counts, source=source,
                                space=model.space.to_dict(), scale=_scene_scale(data or info.data),
                                evidence=evidence.manifest_entry(plan, len(cams), info.downscale),
                                sizes={k: len(v) for k, v in files.items()},
                                texel_filter=model.texel_filter)
        files[mf.MANIFEST] = json.dumps(man, indent=2).encode()
        t0, c0 = time.monotonic(), time.process_time()
        _write_files(tmp, files, (lambda d: wprog(3 * n_pages + d)) if wprog else None)
        _move_into_place(tmp, out, force)
        timings["write"], cpu["write"] = time.monotonic() - t0, time.process_time() - c0
    except BaseException:
        _cleanup(tmp, made)
        raise
    return BakeReport(out, counts, len(pages), {k: len(v) for k, v in files.items()},
                      time.monotonic() - t_start, timings, notes, {**vis.seconds, "strides": vis.strides}, cpu)


def sky_quads(sky, patch: int):
    """The sky's cube as quads for the asset (models/sky): ``(corners [S, 4, 3]`` float64 world
    array, ``occupied [S, P, P]`` all True, ``features [S, P, P, 8]`` uint8``)``, with as many quads
    per face side as put their texel centres on the sky's lattice (exactly, where ``nodes - 1`` is
    a multiple of ``patch - 1``)."""
    from heritage_nerf.models import sky as sk

    k = sk.quads_per_side(sky.nodes, patch)
    corners, _ = sk.face_quads(sky, k)
    feats = sk.bake_texels(sky, k, patch)
    return corners.numpy(), torch.ones(feats.shape[:3], dtype=torch.bool), feats


def _scene_scale(scene_dir) -> dict:
    """The scene's metric scale for the manifest (measure/scale; unscaled when it has none)."""
    from heritage_nerf.measure.scale import UNSCALED, ScaleError, read_scale

    try:
        return read_scale(scene_dir).to_json()
    except (ScaleError, OSError, ValueError):
        return UNSCALED.to_json()


def encode_pages(corners, occ: torch.Tensor, feats: torch.Tensor, patch: int, page: int, progress=None,
                 plan=None):
    """Binary mesh (bake/mesh) and feature PNG bytes of every atlas page.

    Args: ``corners [Q, 4, 3]`` world corners V00, V10, V11, V01 of the kept quads (array),
        ``occ [Q, P, P]`` bool and ``feats [Q, P, P, 8]`` uint8 texel values (bake/textures);
        ``progress``: optional ``progress(files_encoded)``; ``plan``: the pages (default
        ``atlas.plan_pages`` of all quads).
    Returns: ``(files {name: bytes}, pages [manifest page entries])``.
    """
    files, pages = {}, []
    tick = progress or (lambda d: None)
    for pg in plan if plan is not None else atlas.plan_pages(len(corners), patch, page):
        names = mf.page_files(pg.index)
        sl = slice(pg.first, pg.first + pg.count)
        f0, f1 = pack_features(occ[sl], feats[sl])
        files[names["mesh"]], n_vertices = mesh_bytes(np.asarray(corners[sl]))
        tick(3 * pg.index + 1)
        files[names["feat0"]] = rgba_png(atlas.page_image(pg, f0))
        tick(3 * pg.index + 2)
        files[names["feat1"]] = rgba_png(atlas.page_image(pg, f1))
        tick(3 * pg.index + 3)
        pages.append({**names, "quads": pg.count, "vertices": n_vertices, "width": pg.width,
                      "height": pg.height})
    return files, pages


def _spread(values: list[int]) -> dict:
    """``{"min", "median", "max"}`` of a non-empty list (the per-camera lattice strides)."""
    v = sorted(values) or [0]
    return {"min": v[0], "median": v[len(v) // 2], "max": v[-1]}


def write_asset(out_dir, files: dict[str, bytes], force: bool = False) -> Path:
    """Write ``files`` (``{name: bytes}``) as the directory ``out_dir``, atomically (complete or
    absent); refuses a non-empty ``out_dir`` unless ``force``. Returns the path."""
    out = Path(out_dir)
    _check_target(out, force)
    tmp, made = _make_temp(out)
    try:
        _write_files(tmp, files)
        _move_into_place(tmp, out, force)
    except BaseException:
        _cleanup(tmp, made)
        raise
    return out


def _write_files(tmp: Path, files: dict[str, bytes], progress=None) -> None:
    mask = _umask()
    for i, (name, blob) in enumerate(files.items()):
        if "/" in name or name.startswith("."):
            raise BakeError(f"bad asset file name {name!r}")
        os.chmod(write_atomic(tmp / name, blob), 0o644 & ~mask)
        if progress:
            progress(i + 1)
    os.chmod(tmp, 0o755 & ~mask)  # mkdtemp and write_atomic make private files: an asset is served
    _fsync_dir(tmp)


def _cleanup(tmp: Path | None, made: list[Path]) -> None:
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)
    for d in made:
        try:
            d.rmdir()
        except OSError:
            pass


def _check_target(out: Path, force: bool) -> None:
    if out.is_dir():
        if any(out.iterdir()) and not force:
            raise BakeError(f"{out} already exists and is not empty (use --force to replace it)")
    elif out.exists() or out.is_symlink():
        raise BakeError(f"{out} exists and is not a directory")


def _make_temp(out: Path) -> tuple[Path, list[Path]]:
    """Create ``out``'s missing parents and the temporary sibling ``out.tmp-XXXX``; returns it
    and the parents created (deepest first), or raises :class:`BakeError`."""
    made = []
    parent = out.absolute().parent
    p = parent
    while not p.exists():
        made.append(p)
        p = p.parent
    try:
        for d in reversed(made):
            d.mkdir()
        tmp = Path(tempfile.mkdtemp(prefix=f"{out.name}.tmp-", dir=parent))
    except OSError as e:
        _cleanup(None, made)
        raise BakeError(f"cannot write the asset to {out}: {e.strerror or e}") from None
    return tmp, made


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _move_into_place(tmp: Path, out: Path, force: bool) -> None:
    """Rename the finished ``tmp`` to ``out`` (replacing an empty directory, or with ``force``
    a full one, which is moved aside first and deleted once the new one is in place)."""
    old = None
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise BakeError(f"{out} appeared while baking and is not empty")
        old = Path(tempfile.mkdtemp(prefix=f"{out.name}.old-", dir=out.absolute().parent))
        os.replace(out, old / out.name)
    elif out.is_dir():
        out.rmdir()
    os.replace(tmp, out)
    _fsync_dir(out.absolute().parent)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)

