"""Measuring on baked assets: metric lengths against truth, and the evidence map against held-out error.

Writes the ``measure`` section of ``benchmarks/results.md`` (and ``measure_results.json``):

- **kitchen** (7-Scenes redkitchen, metric RGB-D): five distances between points picked from the
  sensor depth of held-out frames, measured with the viewer's maths (measure/pick: the surface
  under the same pixel on the baked asset) times the asset's sensor scale. The points are chosen
  by a fixed rule, not by looking at the asset: in each of five held-out frames spread over the
  split, among pixels on an 8-px grid inside the central 80 % of the image whose sensor depth is
  valid and locally smooth (within 1 % of its 5 x 5 median), the two farthest apart in 3-D.
  Truth: those pixels' sensor depths back-projected with the frame's pose, in metres.
- **photo capture with known geometry**: the kitchen's 100 colour frames alone through
  ``hnerf process --images`` (COLMAP: its own poses, arbitrary scale), the scale set from one
  distance between two photos' camera centres (``hnerf scale --cameras``), the other
  camera-centre distances against the truth: the same frames' metric poses of the RGB-D capture
  (7-Scenes' tracked poses, in metres). Lego's renders were tried first: COLMAP placed their
  symmetric views wrongly (median camera error 2.5 units on a 3-unit orbit), so no scale
  could be checked on them.
- **fox** evidence: per baked quad, its training-photo count against its held-out squared error
  (Spearman), held-out PSNR per view band, and the weakly seen regions.

    .venv/bin/python benchmarks/measure_bench.py --kitchen-asset DIR --photo-scene DIR --fox-asset DIR
    .venv/bin/python benchmarks/measure_bench.py --make [--minutes 10]   # trains and bakes what is missing
"""

from __future__ import annotations

import argparse
import itertools
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))
from results import update_section  # noqa: E402

SHARED = REPO.parent / "shared" / "datasets"
STORE = HERE / "measure_results.json"
SYNTH_M_PER_UNIT = 0.5
"""The rendered capture "scaled by a known factor": one fox scene unit is taken as 0.5 m."""
WORK = REPO / "runs" / "measure-bench"


# ------------------------------------------------------------------------------------------ kitchen
def pick_pairs(depth: np.ndarray, grid: int = 8, margin: float = 0.1, smooth: float = 0.01,
               band: tuple[float, float] | None = (25.0, 75.0)):
    """Candidate pixels of a depth map ``[H, W]`` (metres or units; 0 = invalid) by the module's
    rule: ``(ys, xs)``. ``band``: keep depths between these percentiles of the frame's valid
    depths (None: all)."""
    from scipy.ndimage import median_filter

    h, w = depth.shape
    med = median_filter(depth, size=5)
    ys, xs = np.mgrid[int(h * margin):int(h * (1 - margin)):grid, int(w * margin):int(w * (1 - margin)):grid]
    ys, xs = ys.reshape(-1), xs.reshape(-1)
    d = depth[ys, xs]
    ok = (d > 0) & (med[ys, xs] > 0) & (np.abs(d - med[ys, xs]) <= smooth * d)
    if band is not None:
        lo, hi = np.percentile(depth[depth > 0], band)
        ok &= (d >= lo) & (d <= hi)
    return ys[ok], xs[ok]


def backproject(cam, xs, ys, z) -> np.ndarray:
    """World points ``[M, 3]`` of pixels (centres) at z-depth ``z`` (world units, along -z)."""
    fx, fy, cx, cy = cam.intrinsics.double().numpy()
    x = (xs + 0.5 - cx) / fx * z
    y = -(ys + 0.5 - cy) / fy * z  # OpenGL: y up, image rows down
    p = np.stack([x, y, -z, np.ones_like(z)], 1)
    return (cam.c2w.double().numpy() @ p.T).T[:, :3]


def kitchen(asset_dir: Path, scene_dir: Path, band: tuple[float, float] | None = (25.0, 75.0)) -> dict:
    import torch

    from heritage_nerf.data import load_scene
    from heritage_nerf.measure.pick import pick_points
    from heritage_nerf.measure.scale import read_scale
    from heritage_nerf.models.views import scene_camera
    from heritage_nerf.render import load_asset

    asset = load_asset(asset_dir)
    scale = read_scale(asset_dir)
    if scale.method != "sensor":
        raise SystemExit(f"{asset_dir}: expected the sensor scale of an RGB-D capture, got {scale.method}")
    mpu = scale.metres_per_unit
    scene = load_scene(scene_dir, "test", 1)
    frames = np.linspace(0, scene.num_images - 1, 5).round().astype(int)
    rows = []
    for i in frames:
        cam = scene_camera(scene, int(i))
        depth = scene.depths[i].numpy()
        ys, xs = pick_pairs(depth, band=band)
        pts = backproject(cam, xs, ys, depth[ys, xs])
        dd = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
        a, b = np.unravel_index(np.argmax(dd), dd.shape)
        truth_m = float(dd[a, b]) * mpu
        px = torch.tensor([[xs[a] + 0.5, ys[a] + 0.5], [xs[b] + 0.5, ys[b] + 0.5]])
        got, hit = pick_points(asset, cam, px)
        row = {"frame": scene.names[i] if hasattr(scene, "names") else int(i), "pixels": px.tolist(),
               "truth_m": truth_m, "hit": bool(hit.all())}
        if hit.all():
            meas = float((got[0] - got[1]).norm()) * mpu
            row.update(measured_m=meas, error_pct=100 * abs(meas - truth_m) / truth_m)
            # how far each picked point is from its sensor point, along the ray (cm)
            row["depth_offset_cm"] = [float(np.linalg.norm(got[k].numpy() - pts[[a, b][k]]) * mpu * 100)
                                      for k in range(2)]
        rows.append(row)
    errs = [r["error_pct"] for r in rows if "error_pct" in r]
    return {"asset": str(asset_dir), "metres_per_unit": mpu, "rows": rows, "band": band,
            "max_error_pct": max(errs) if len(errs) == len(rows) else None,
            "within_2pct": sum(e <= 2 for e in errs)}


# ------------------------------------------------------------------------------- photo capture
def photo_capture(sfm_dir: Path, metric_dir: Path) -> dict:
    """Camera-centre distances of a COLMAP photo capture, scaled from one length, against the
    metric poses of the same frames (the RGB-D capture's, in metres)."""
    from heritage_nerf.measure.scale import camera_centres, read_scale

    metric = json.loads((metric_dir / "transforms.json").read_text())
    mpu_true = read_scale(metric_dir).metres_per_unit
    return _compare_centres(sfm_dir, {Path(k).stem: v * mpu_true for k, v in camera_centres(metric).items()})


def _compare_centres(sfm_dir: Path, truth: dict) -> dict:
    """Set the scale of ``sfm_dir`` from its longest true baseline, compare the other distances."""
    from heritage_nerf.measure.scale import camera_centres, read_scale

    est = camera_centres(json.loads((sfm_dir / "transforms.json").read_text()))
    names = sorted(n for n in est if Path(n).stem in truth)
    t = {n: truth[Path(n).stem] for n in names}
    pairs = list(itertools.combinations(names, 2))
    # the reference length: the two registered cameras farthest apart (a long baseline, as on site)
    ref = max(pairs, key=lambda p: np.linalg.norm(t[p[0]] - t[p[1]]))
    ref_m = float(np.linalg.norm(t[ref[0]] - t[ref[1]]))
    cmd = [sys.executable, "-m", "heritage_nerf.cli.main", "scale", str(sfm_dir), "--cameras",
           Path(ref[0]).name, Path(ref[1]).name, "--distance", f"{ref_m:.9f}"]
    subprocess.run(cmd, check=True, capture_output=True)
    mpu = read_scale(sfm_dir).metres_per_unit
    errs = []
    for a, b in pairs:
        tm = float(np.linalg.norm(t[a] - t[b]))
        if {a, b} == set(ref) or tm < 0.25 * ref_m:
            continue  # the reference itself; short baselines (neighbouring frames) say little
        errs.append(100 * abs(float(np.linalg.norm(est[a] - est[b])) * mpu - tm) / tm)
    errs = np.array(errs)
    return {"scene": str(sfm_dir), "registered": len(names), "of": len(truth),
            "reference": [Path(x).name for x in ref], "reference_m": ref_m, "pairs": int(errs.size),
            "median_error_pct": float(np.median(errs)), "p95_error_pct": float(np.percentile(errs, 95)),
            "max_error_pct": float(errs.max()), "within_1pct": float((errs <= 1).mean())}


def render_photos(asset_dir: Path, scene_dir: Path, out: Path, downscale: int = 4) -> dict[str, list]:
    """Render ``asset_dir`` at every training camera of ``scene_dir`` as JPEG "photos" in ``out``;
    returns ``{file name: camera centre}`` (the exact truth of a capture of them)."""
    from PIL import Image

    from heritage_nerf.data import load_scene
    from heritage_nerf.models.views import scene_camera
    from heritage_nerf.render import load_asset, render_asset

    asset = load_asset(asset_dir)
    scene = load_scene(scene_dir, "train", downscale)
    out.mkdir(parents=True, exist_ok=True)
    truth = {}
    for i in range(scene.num_images):
        cam = scene_camera(scene, i)
        rgb = render_asset(asset, cam)["rgb"].clamp(0, 1).numpy()
        name = f"render_{i:03d}.jpg"
        Image.fromarray((rgb * 255 + 0.5).astype(np.uint8)).save(out / name, quality=95)
        truth[name] = cam.c2w[:3, 3].double().tolist()
    (out.parent / f"{out.name}-truth.json").write_text(json.dumps(truth))
    return truth


def synthetic_capture(sfm_dir: Path, truth_file: Path, metres_per_unit: float) -> dict:
    """Like :func:`photo_capture`, the truth being the exact cameras the photos were rendered from,
    times a known factor (the scene "scaled by a known factor")."""
    truth = {Path(k).stem: np.asarray(v) * metres_per_unit for k, v in json.loads(truth_file.read_text()).items()}
    return _compare_centres(sfm_dir, truth)


def fox(asset_dir: Path, scene_dir: Path, downscale: int = 4) -> dict:
    from heritage_nerf.data import load_scene
    from heritage_nerf.measure.evidence import error_by_views, heldout_error, read_evidence, spearman, weak_regions
    from heritage_nerf.models.views import scene_camera
    from heritage_nerf.render import load_asset

    asset = load_asset(asset_dir)
    ev = read_evidence(asset)
    test = load_scene(scene_dir, "test", downscale)
    cams = [scene_camera(test, i) for i in range(test.num_images)]
    err, cnt = heldout_error(asset, cams, [test.images[i].numpy() for i in range(test.num_images)])
    shown = cnt > 0
    mean_err = np.where(shown, err / np.maximum(cnt, 1), 0)
    rho = spearman(ev.views[shown], mean_err[shown])
    train = load_scene(scene_dir, "train", downscale)
    centres = np.stack([scene_camera(train, i).c2w[:3, 3].double().numpy() for i in range(train.num_images)])
    cube = asset.manifest["cube"]
    regions = weak_regions(ev, centres, box=(cube["centre"], cube["half"]))
    return {"asset": str(asset_dir), "heldout_views": test.num_images, "quads": int(len(ev.views)),
            "quads_shown": int(shown.sum()), "spearman_views_vs_error": rho,
            "bands": error_by_views(ev.views, err, cnt),
            "weak_regions": [r.__dict__ for r in regions]}


# ------------------------------------------------------------------------------------------- making
def make(minutes: float) -> dict[str, Path]:
    """Train + bake the kitchen and fox, process the kitchen photos, where not already in WORK."""
    sys.path.insert(0, str(REPO / "src"))
    from heritage_nerf.bake import bake_run
    from heritage_nerf.training import train

    WORK.mkdir(parents=True, exist_ok=True)
    out = {}
    kitchen_scene = REPO / "runs" / "bench-scenes" / "kitchen"
    if not (kitchen_scene / "transforms.json").is_file():
        subprocess.run([sys.executable, "-m", "heritage_nerf.cli.main", "process", "--rgbd",
                        str(SHARED / "7scenes_redkitchen_tsdf_fusion" / "data"), "--out", str(kitchen_scene)],
                       check=True)
    # the kitchen with 10x the default depth weight: geometry first, for measuring (2/5 -> see results)
    for name, data, ds, over in (("kitchen", kitchen_scene, 4, {"depth_weight": 0.2}),
                                 ("fox", SHARED / "instant_ngp_fox" / "fox", 4, {})):
        run, asset = WORK / name / "run", WORK / name / "asset"
        if not (asset / "manifest.json").is_file():
            train(data, run, preset="fast", minutes=minutes, downscale=ds, device="cpu", overrides=over)
            bake_run(run, asset, force=True)
        out[name] = asset
    photos = WORK / "kitchen-photos"
    if not (photos / "transforms.json").is_file():
        subprocess.run([sys.executable, "-m", "heritage_nerf.cli.main", "process", "--images",
                        str(kitchen_scene / "images"), "--out", str(photos), "--matcher", "sequential",
                        "--camera-sharing", "single", "--kind", "room"], check=True)
    out["photos"] = photos
    renders, synth = WORK / "fox-renders", WORK / "fox-renders-sfm"
    if not (synth / "transforms.json").is_file():
        render_photos(out["fox"], SHARED / "instant_ngp_fox" / "fox", renders)
        subprocess.run([sys.executable, "-m", "heritage_nerf.cli.main", "process", "--images", str(renders),
                        "--out", str(synth), "--camera-model", "SIMPLE_PINHOLE", "--camera-sharing", "single",
                        "--overwrite"], check=True)
    out["synthetic"], out["synthetic_truth"] = synth, WORK / "fox-renders-truth.json"
    return out


def _error_table(c: dict) -> list[str]:
    """The distance-error row of a :func:`_compare_centres` result, as markdown lines."""
    return ["| median error | 95th percentile | max | within 1 % |", "|---|---|---|---|",
            f"| {c['median_error_pct']:.3f} % | {c['p95_error_pct']:.3f} % | {c['max_error_pct']:.3f} % | "
            f"{100 * c['within_1pct']:.1f} % |", ""]


def table(r: dict) -> str:
    md = []
    k = r.get("kitchen")
    if k:
        md += ["### Metric lengths on the kitchen (sensor scale)", "",
               f"Asset `{k['asset']}`, {k['metres_per_unit']:.4f} m per unit. Points: the module's rule "
               "(benchmarks/measure_bench.py), truth from the held-out frames' sensor depth.", "",
               "| frame | truth (m) | measured on the asset (m) | error | picked point vs sensor point (cm) |",
               "|---|---|---|---|---|"]
        for row in k["rows"]:
            if "error_pct" in row:
                off = ", ".join(f"{v:.1f}" for v in row["depth_offset_cm"])
                md.append(f"| {row['frame']} | {row['truth_m']:.3f} | {row['measured_m']:.3f} | "
                          f"{row['error_pct']:.2f} % | {off} |")
            else:
                md.append(f"| {row['frame']} | {row['truth_m']:.3f} | no surface under a point | – | – |")
        md += ["", f"Within 2 %: {k['within_2pct']} of {len(k['rows'])}.", ""]
    lg = r.get("photos")
    if lg:
        md += ["### Scale from one length on a photo capture (the kitchen's colour frames through COLMAP)", "",
               f"{lg['registered']} of {lg['of']} photos registered; scale set from the camera centres of "
               f"{lg['reference'][0]} and {lg['reference'][1]} ({lg['reference_m']:.3f} m apart by the metric "
               f"poses, `hnerf scale --cameras`). The other {lg['pairs']} camera-centre distances (baselines of at "
               "least a quarter of the reference) against the metric poses (7-Scenes' tracked poses):", "",
               *_error_table(lg)]
    sy = r.get("synthetic")
    if sy:
        md += ["### Scale from one length on a capture of known geometry (renders through COLMAP)", "",
               f"The fox's baked asset rendered at its {sy['of']} training cameras (JPEG \"photos\"), then "
               f"`hnerf process --images` (COLMAP, its own poses and scale); {sy['registered']} registered. "
               f"Truth: the cameras the renders were made from, one scene unit taken as {SYNTH_M_PER_UNIT} m. "
               f"Scale set from {sy['reference'][0]} – {sy['reference'][1]} ({sy['reference_m']:.3f} m, "
               f"`hnerf scale --cameras`); the other {sy['pairs']} distances of at least a quarter of it:", "",
               *_error_table(sy)]
    f = r.get("fox")
    if f:
        md += ["### Evidence map against held-out error (fox)", "",
               f"{f['quads']} baked quads, {f['quads_shown']} of them shown in the {f['heldout_views']} held-out "
               f"views. Spearman correlation between a quad's training-photo count and its held-out squared "
               f"error: **{f['spearman_views_vs_error']:.3f}** (negative: fewer photos, more error).", "",
               "| training photos per quad | quads shown | held-out samples | held-out PSNR |", "|---|---|---|---|"]
        for b in f["bands"]:
            psnr = f"{b['psnr']:.2f} dB" if b["samples"] else "–"
            md.append(f"| {b['band']} | {b['quads']} | {b['samples']} | {psnr} |")
        md += ["", "Weakly seen regions (at most 1 photo, biggest first): "
               + "; ".join(f"{w['quads']} quads at ({', '.join(f'{c:.2f}' for c in w['centre'])})"
                           for w in f["weak_regions"][:5]), ""]
    return "\n".join(md)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kitchen-asset", type=Path)
    ap.add_argument("--kitchen-scene", type=Path, default=REPO / "runs" / "bench-scenes" / "kitchen")
    ap.add_argument("--photo-scene", type=Path, help="the kitchen photos through hnerf process --images")
    ap.add_argument("--render-photos", nargs=2, type=Path, metavar=("ASSET", "OUT"),
                    help="render ASSET at the fox's training cameras into OUT (then hnerf process OUT)")
    ap.add_argument("--synthetic-scene", type=Path, help="hnerf process of the rendered photos")
    ap.add_argument("--synthetic-truth", type=Path, help="the -truth.json written beside them")
    ap.add_argument("--fox-asset", type=Path)
    ap.add_argument("--fox-scene", type=Path, default=SHARED / "instant_ngp_fox" / "fox")
    ap.add_argument("--make", action="store_true",
                    help="train / bake / process what is missing (in runs/measure-bench)")
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--note", default="", help="a sentence on how the runs were made, put above the tables")
    args = ap.parse_args()
    if args.make:
        made = make(args.minutes)
        args.kitchen_asset = args.kitchen_asset or made["kitchen"]
        args.fox_asset = args.fox_asset or made["fox"]
        args.photo_scene = args.photo_scene or made["photos"]
        args.synthetic_scene = args.synthetic_scene or made["synthetic"]
        args.synthetic_truth = args.synthetic_truth or made["synthetic_truth"]
    store = json.loads(STORE.read_text()) if STORE.exists() else {}
    t0 = time.time()
    if args.kitchen_asset:
        store["kitchen"] = kitchen(args.kitchen_asset, args.kitchen_scene)
    if args.render_photos:
        render_photos(args.render_photos[0], args.fox_scene, args.render_photos[1])
        return 0
    if args.photo_scene:
        store["photos"] = photo_capture(args.photo_scene, args.kitchen_scene)
    if args.synthetic_scene:
        store["synthetic"] = synthetic_capture(args.synthetic_scene, args.synthetic_truth, SYNTH_M_PER_UNIT)
    if args.fox_asset:
        store["fox"] = fox(args.fox_asset, args.fox_scene)
    if args.note:
        store["note"] = args.note
    md = (store.get("note", "") + "\n\n" if store.get("note") else "") + table(store)
    print(md)
    print(f"({time.time() - t0:.0f} s)", file=sys.stderr)
    if not args.no_write:
        STORE.write_text(json.dumps(store, indent=1) + "\n")
        update_section("measure", md, title="Measuring: metric lengths and the evidence map")
    return 0


if __name__ == "__main__":
    sys.exit(main())
