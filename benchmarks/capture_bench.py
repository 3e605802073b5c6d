"""Capture benchmark: ``hnerf process`` on the real datasets, printed as a markdown table.

Cases (each skipped with a note when its dataset is missing):

- ``castle``: sceaux_castle, 11 photos (exhaustive matching); focal compared with images/K.txt.
- ``statue``: vggsfm_examples/statue, 9 photos.
- ``british_museum``: vggsfm_examples/british_museum, 10 internet photos of mixed sizes and cameras
  (one set of intrinsics per image size; per-frame intrinsics in transforms.json).
- ``fox``: instant_ngp_fox, 50 photos; camera centres aligned to its transforms.json by a similarity
  (Umeyama) and the error given in % of the reference cameras' extent (largest distance between two
  reference camera centres); also the rotation error after alignment.
- ``fox_video``: the 50 fox JPEGs encoded with PyAV as H.264 (5 fps, width 540), ``--frames 40``,
  sequential matching; pose error as for ``fox`` (frame k of the video is the k-th JPEG).
- ``kitchen``: 7-Scenes redkitchen, all 100 RGB-D frames.

Usage::

    .venv/bin/python benchmarks/capture_bench.py [--cases castle,fox] [--max-size 1600] [--json out.json]
"""

from __future__ import annotations  # noqa: I001  (zlib must come first)

import zlib  # noqa: F401  (before pycolmap; see heritage_nerf.capture.sfm)

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from heritage_nerf.capture import CaptureError, CaptureOptions, process_images, process_rgbd, process_video  # noqa: E402
from heritage_nerf.capture.frames import encode_video  # noqa: E402
from heritage_nerf.capture.geometry import umeyama  # noqa: E402

CASES = ("castle", "statue", "british_museum", "fox", "fox_video", "kitchen")


def datasets_dir() -> Path:
    return Path(os.environ.get("HNERF_SHARED", REPO.parent / "shared")) / "datasets"


def pose_error(scene: Path, reference: dict[str, np.ndarray]) -> dict:
    """Align our camera centres to ``reference`` (name stem -> 4x4 c2w) and measure the residual."""
    t = json.loads((scene / "transforms.json").read_text())
    ours, ref = [], []
    for f in t["frames"]:
        stem = Path(f["file_path"]).stem
        if stem in reference:
            ours.append(np.array(f["transform_matrix"]))
            ref.append(reference[stem])
    ours, ref = np.stack(ours), np.stack(ref)
    s, r, tr = umeyama(ours[:, :3, 3], ref[:, :3, 3])
    aligned = s * ours[:, :3, 3] @ r.T + tr
    err = np.linalg.norm(aligned - ref[:, :3, 3], axis=1)
    c = ref[:, :3, 3]
    extent = float(np.max(np.linalg.norm(c[:, None] - c[None], axis=-1)))
    rel = r[None] @ ours[:, :3, :3]
    cos = np.clip((np.einsum("nij,nij->n", rel, ref[:, :3, :3]) - 1) / 2, -1, 1)
    rot = np.degrees(np.arccos(cos))
    return {"matched": len(ours), "extent": extent, "rms_pct": 100 * float(np.sqrt((err**2).mean())) / extent,
            "max_pct": 100 * float(err.max()) / extent, "rot_deg_mean": float(rot.mean())}


def fox_reference(fox: Path) -> dict[str, np.ndarray]:
    data = json.loads((fox / "transforms.json").read_text())
    return {Path(f["file_path"]).stem: np.array(f["transform_matrix"]) for f in data["frames"]
            if (fox / f["file_path"]).exists()}


def run_case(name: str, ds: Path, work: Path, max_size: int) -> dict:
    out = work / name
    opts = CaptureOptions(max_size=max_size, overwrite=True)
    row: dict = {"case": name}
    t0 = time.perf_counter()
    if name == "castle":
        report = process_images(ds / "sceaux_castle" / "images", out, opts)
        k = np.loadtxt(ds / "sceaux_castle" / "images" / "K.txt")
        t = json.loads((out / "transforms.json").read_text())
        scale = t["w"] / 2832.0
        ref = k[0, 0] * scale
        row["note"] = f"focal {t['fl_x']:.0f} px vs K.txt {ref:.0f} px ({100 * (t['fl_x'] / ref - 1):+.1f} %)"
    elif name == "statue":
        report = process_images(ds / "vggsfm_examples" / "statue" / "images", out, opts)
    elif name == "british_museum":
        report = process_images(ds / "vggsfm_examples" / "british_museum" / "images", out, opts)
        t = json.loads((out / "transforms.json").read_text())
        row["note"] = f"{report.cameras} cameras, per_frame_intrinsics={t['per_frame_intrinsics']}"
    elif name == "fox":
        fox = ds / "instant_ngp_fox" / "fox"
        report = process_images(fox / "images", out, opts)
        row["pose"] = pose_error(out, fox_reference(fox))
    elif name == "fox_video":
        fox = ds / "instant_ngp_fox" / "fox"
        jpgs = sorted((fox / "images").glob("*.jpg"))
        video = encode_video(jpgs, work / "fox.mp4", fps=5, width=540)
        report = process_video(video, out, CaptureOptions(max_size=max_size, overwrite=True, frames=40))
        ref = fox_reference(fox)
        by_index = {f"frame_{i:06d}": ref[p.stem] for i, p in enumerate(jpgs) if p.stem in ref}
        row["pose"] = pose_error(out, by_index)
    elif name == "kitchen":
        report = process_rgbd(ds / "7scenes_redkitchen_tsdf_fusion" / "data", out, opts)
    else:
        raise ValueError(name)
    row["seconds"] = time.perf_counter() - t0
    row["report"] = report.to_json()
    return row


def table(rows: list[dict]) -> str:
    lines = [
        "| case | registered / in | reproj. error (px) | points | pose error (% of extent, RMS / max) "
        "| rot. error (°) | seconds per step | total s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        if "error" in row:
            lines.append(f"| {row['case']} | failed: {row['error']} | | | | | | |")
            continue
        r = row["report"]
        reproj = "n/a" if r["mean_reprojection_error"] is None else f"{r['mean_reprojection_error']:.3f}"
        pose = row.get("pose")
        pose_s = f"{pose['rms_pct']:.2f} / {pose['max_pct']:.2f} ({pose['matched']} cams)" if pose else "n/a"
        rot_s = f"{pose['rot_deg_mean']:.2f}" if pose else "n/a"
        steps = ", ".join(f"{k} {v:.1f}" for k, v in r["timings"].items())
        lines.append(
            f"| {row['case']} | {r['images_registered']} / {r['images_in']} | {reproj} | {r['points']} | {pose_s} "
            f"| {rot_s} | {steps} | {row['seconds']:.0f} |"
        )
    notes = [f"- {row['case']}: {row['note']}" for row in rows if row.get("note")]
    return "\n".join(lines + ([""] + notes if notes else []))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", default=",".join(CASES), help=f"comma-separated subset of {','.join(CASES)}")
    p.add_argument("--max-size", type=int, default=1600)
    p.add_argument("--json", type=Path, help="also save the rows as JSON")
    p.add_argument("--keep", type=Path, help="write the scenes here instead of a temporary folder")
    p.add_argument("--no-write", action="store_true", help="do not update benchmarks/results.md")
    args = p.parse_args(argv)
    ds = datasets_dir()
    if not ds.is_dir():
        print(f"shared datasets not found at {ds}; set HNERF_SHARED", file=sys.stderr)
        return 2
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        for name in args.cases.split(","):
            print(f"[capture_bench] {name} ...", file=sys.stderr, flush=True)
            try:
                rows.append(run_case(name, ds, work, args.max_size))
            except (CaptureError, FileNotFoundError) as e:
                rows.append({"case": name, "error": str(e).splitlines()[0]})
    head = f"capture benchmark (max size {args.max_size} px, {os.cpu_count()} CPU threads, pycolmap on CPU)"
    print(head + "\n")
    print(table(rows))
    if not args.no_write:
        sys.path.insert(0, str(REPO / "benchmarks"))
        from results import update_section

        update_section("capture", f"{head}. Command: `.venv/bin/python benchmarks/capture_bench.py`.\n\n"
                       + table(rows), title="Capture: hnerf process on real data")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
