"""More photos for a project, measured as a user meets it (issue 29, item 5).

On a fresh ``hnerf serve`` (one worker, every setting at its default):

1. a project of the first 25 fox photos (by name), one pipeline job at the form's defaults;
2. an annotation placed on the result, then the other 25 photos uploaded and a pipeline with
   ``add_photos`` (the upload page's default once a capture exists);
3. a second project of all 50 photos, one pipeline from scratch.

Per job: seconds (created to done: the viewer open), held-out PSNR of its asset on its own held-out
photos; for the second job also the first asset on the second job's held-out photos, whether the
second job's process registered into the first reconstruction, how far the first photos' camera
centres moved (share of the scene's extent) and how far the annotation's anchor moved in pixels of
the first photos. The orbit videos are switched off (``"video": false``): they follow the job and
take nothing from it. The ``add-photos`` section of benchmarks/results.md is rewritten.

    .venv/bin/python benchmarks/add_photos.py [--src OTHER/src] [--keep]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))

from first_capture import SHARED, _commit, start_server, wait_job  # noqa: E402
from first_capture import eval_asset as _eval_asset  # noqa: E402
from results import update_section  # noqa: E402

STORE = HERE / "add_photos.json"


def upload(c, pid: str, photos: list[Path]) -> None:
    for p in photos:
        with open(p, "rb") as f:
            c.post(f"/api/projects/{pid}/uploads", files=[("files", (p.name, f, "image/jpeg"))]).raise_for_status()


def run_job(c, pid: str, body: dict, timeout_s: float) -> dict:
    t0 = time.time()
    r = c.post(f"/api/projects/{pid}/jobs", json=body)
    if r.status_code != 200:
        raise SystemExit(f"job refused: {r.text}")
    jid = r.json()["id"]
    job, ended = wait_job(c, jid, time.monotonic() + timeout_s)
    if not ended:
        c.post(f"/api/jobs/{jid}/cancel")
        raise SystemExit(f"job {jid} ran past {timeout_s} s")
    if job["state"] != "done":
        raise SystemExit(f"job {jid} ended {job['state']}: {job['error']}")
    st = job["result"]["stages"]
    return {"id": jid, "seconds": round(time.time() - t0, 1), "steps": st["train"]["step"],
            "train_s": round(st["train"]["elapsed"], 1), "psnr": st["evaluate"]["metrics"]["psnr"],
            "views": st["evaluate"]["views"], "previous": st["evaluate"].get("previous"),
            "started_from": st["train"].get("started_from"), "scene": st["process"]["scene"],
            "budget_min": (job["result"].get("plan") or {}).get("budget_minutes")}


def eval_asset(asset: Path, scene: Path, src: Path | None) -> float:
    """Held-out PSNR of ``asset`` on ``scene``'s test photos (``hnerf eval --asset``)."""
    return _eval_asset(asset, src, data=scene)["psnr"]


def project(point: np.ndarray, frame: dict, t: dict) -> np.ndarray:
    """Pixel of world point ``point [3]`` in a scene frame (OpenGL c2w, the scene's pinhole)."""
    c2w = np.asarray(frame["transform_matrix"], np.float64)
    x = np.linalg.inv(c2w) @ np.append(point, 1.0)
    fx, fy = float(frame.get("fl_x", t["fl_x"])), float(frame.get("fl_y", t["fl_y"]))
    cx, cy = float(frame.get("cx", t["cx"])), float(frame.get("cy", t["cy"]))
    return np.array([cx + fx * x[0] / -x[2], cy - fy * x[1] / -x[2]])


def anchor_moved_px(data: Path, scene1: str, scene2: str, anchor: np.ndarray) -> float:
    """Largest distance (px at the capture size) between the anchor's projections into each first
    photo under the first and the second scene's cameras: how far it moved on those photos."""
    t1 = json.loads((data / scene1 / "transforms.json").read_text())
    t2 = json.loads((data / scene2 / "transforms.json").read_text())
    f2 = {f["file_path"]: f for f in t2["frames"]}
    moved = [np.linalg.norm(project(anchor, f, t1) - project(anchor, f2[f["file_path"]], t2))
             for f in t1["frames"] if f["file_path"] in f2]
    return float(max(moved))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--src", type=Path, help="another checkout's src/ to run (PYTHONPATH)")
    ap.add_argument("--keep", action="store_true")
    ap.add_argument("--timeout-min", type=float, default=40.0, help="per job")
    args = ap.parse_args(argv)
    import httpx

    photos = sorted((SHARED / "instant_ngp_fox" / "fox" / "images").glob("*.jpg"))
    if len(photos) < 50:
        raise SystemExit("the shared fox photos are needed (../shared/datasets/instant_ngp_fox)")
    tmp = Path(tempfile.mkdtemp(prefix="add-photos-"))
    data = tmp / "data"
    proc, url = start_server(data, args.src, tmp / "serve.log")
    row = {"date": time.strftime("%Y-%m-%d %H:%M"), "commit": _commit(args.src)}
    try:
        c = httpx.Client(base_url=url, timeout=120)
        timeout = 60 * args.timeout_min
        pid = c.post("/api/projects", json={"title": "fox, two visits"}).json()["id"]
        upload(c, pid, photos[:25])
        row["first"] = run_job(c, pid, {"kind": "pipeline", "video": False}, timeout)
        t1 = json.loads((data / row["first"]["scene"] / "transforms.json").read_text())
        anchor = np.mean(np.asarray(t1["aabb"], np.float64), 0)  # the middle of the object's box
        c.post(f"/api/projects/{pid}/annotations", json={"title": "middle", "text": "", "anchor": anchor.tolist()})
        upload(c, pid, photos[25:])
        row["second"] = run_job(c, pid, {"kind": "pipeline", "add_photos": True, "video": False}, timeout)
        report = json.loads((data / row["second"]["scene"] / "capture_report.json").read_text())
        row["registration"] = report["extra"].get("registration")
        row["camera_shift"] = report["extra"]["extended"]["camera_shift"]
        row["anchor_moved_px"] = anchor_moved_px(data, row["first"]["scene"], row["second"]["scene"], anchor)
        row["anchor_kept"] = c.get(f"/api/projects/{pid}/annotations").json()[0]["anchor"] == anchor.tolist()
        # both assets on the first job's own held-out photos (the frames are the same)
        row["on_first_views"] = {k: eval_asset(data / "jobs" / row[k]["id"] / "asset", data / row["first"]["scene"],
                                               args.src) for k in ("first", "second")}
        pid2 = c.post("/api/projects", json={"title": "fox, all at once"}).json()["id"]
        upload(c, pid2, photos)
        row["scratch"] = run_job(c, pid2, {"kind": "pipeline", "video": False}, timeout)
    finally:
        proc.send_signal(2)
        try:
            proc.wait(60)
        except Exception:  # noqa: BLE001
            proc.kill()
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)
    STORE.write_text(json.dumps(row, indent=2) + "\n")
    write_section(row)
    print(json.dumps(row, indent=2))
    return 0


def write_section(r: dict) -> None:
    def line(name: str, j: dict, note: str) -> str:
        return (f"| {name} | {j['budget_min']:.1f} | {j['seconds']:.0f} | {j['steps']} | {j['train_s']:.0f} "
                f"| {j['psnr']:.2f} ({j['views']} views) | {note} |")

    s, p, o = r["second"], r["second"]["previous"] or {}, r.get("on_first_views") or {}
    body = [
        "| job | budget (min) | done after s | steps | training s | held-out PSNR of its asset | |",
        "|---|---|---|---|---|---|---|",
        line("first 25 photos", r["first"], "from scratch"),
        line("the other 25 added", s, f"from the first model; the first asset on these views: "
             f"{p.get('previous_psnr', float('nan')):.2f} dB, shipped: {p.get('kept')}"),
        line("all 50 at once", r["scratch"], "from scratch, a project of its own"),
        "",
        f"- On the first job's own {r['first']['views']} held-out photos: the first asset "
        f"{o.get('first', float('nan')):.2f} dB, the second {o.get('second', float('nan')):.2f} dB "
        "(`hnerf eval --asset ... --data FIRST_SCENE`: the two scenes share one frame).",
        f"- Second job's capture: {r['registration']}; the first 25 photos' camera centres moved by "
        f"{100 * r['camera_shift']['median_of_extent']:.3f} % (median) / {100 * r['camera_shift']['max_of_extent']:.3f} % "
        f"(max) of the scene's extent; the annotation placed after the first job (the middle of the object box) "
        f"moved by at most {r['anchor_moved_px']:.2f} px on the first photos (at the capture size), its stored "
        f"anchor unchanged: {r['anchor_kept']}.",
        f"- `hnerf serve` at its defaults, one worker, on the project's 2-core CPU, nothing else running; "
        f"pipeline jobs at the form's defaults (`add_photos` for the second), videos off. Code {r['commit']}, "
        f"{r['date']}. Command: `.venv/bin/python benchmarks/add_photos.py`.",
    ]
    update_section("add-photos", "\n".join(body), "More photos for a project: the fox in two visits")


if __name__ == "__main__":
    sys.exit(main())
