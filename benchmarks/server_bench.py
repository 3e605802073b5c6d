"""Platform server: training speed with live previews at train : render ratios 0.9, 0.8 and 0.5.

Starts ``hnerf serve`` (one worker, SQLite queue) on a fresh data dir, makes a project of a posed
scene (the lego sample, or ``--scene DIR``: e.g. a capture ``hnerf process`` wrote), and for each
condition runs a training job for ``--seconds`` of measurement while a WebSocket client asks for
previews back to back (a new request as soon as a frame arrives): none, then each ratio. With
``--view`` the requests ask for the first training photo's camera (what the job page opens at),
at ``--size`` px wide and the photo's aspect. Reports training steps/s (from the job's progress
events), frames per second and seconds per frame, and the achieved render share of the worker's
wall time, measured by the client (its ``render_seconds``) and as the worker reports it. Writes the
``server`` section of ``benchmarks/results.md``.

    .venv/bin/python benchmarks/server_bench.py [--seconds 40] [--preset fast] [--size 256]
        [--scene SCENE_DIR --downscale 4 --view] [--user-threads]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests" / "server"))
sys.path.insert(0, str(HERE))

from results import update_section  # noqa: E402
from server_helpers import LEGO, Server, make_project, wait_job  # noqa: E402


def _c2w(eye) -> list[float]:
    import numpy as np

    eye = np.asarray(eye, float)
    z = eye / np.linalg.norm(eye)
    x = np.cross([0, 0, 1.0], z)
    x /= np.linalg.norm(x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, np.cross(z, x), z, eye
    return m.T.reshape(-1).tolist()


def measure(srv: Server, pid: str, ratio: float | None, seconds: float, preset: str, size: int,
            downscale: int = 1, view: dict | None = None) -> dict:
    """One training job; the steps/s and share over ``seconds`` after a warm-up."""
    from websockets.sync.client import connect

    with srv.client() as c:
        job = c.post(f"/api/projects/{pid}/jobs", json={"kind": "train", "preset": preset, "steps": 10_000_000,
                                                        "minutes": 600, "downscale": downscale}).json()
    url = srv.url.replace("http", "ws") + f"/api/jobs/{job['id']}/events"
    progress, frames, shares, render_s, psnrs = [], 0, [], 0.0, []
    preview = {"c2w": _c2w([2.2, -2.2, 1.8]), "fovY": 40, "width": size, "output": "rgb", "model": "continuous"}
    if view is not None:
        preview = {**preview, "c2w": view["c2w"], "fovY": view["fovY"],
                   "height": max(8, round(size * view["height"] / view["width"])), "view": {"split": "train", "index": 0}}
    request = {"preview": preview, "ratio": ratio}
    with connect(url, open_timeout=60, max_size=None) as ws:
        t_start, warm, warmed = None, False, False
        while True:
            msg = ws.recv(timeout=120)
            if isinstance(msg, bytes):
                if t_start is None:
                    warmed = True  # the warm-up frame: measuring starts at the next progress event
                    continue
                frames += 1
                ws.send(json.dumps(request))
                continue
            ev = json.loads(msg)
            if ev["type"] == "preview" and t_start is not None:
                render_s += ev["render_seconds"]
                if ev.get("psnr") is not None:
                    psnrs.append(ev["psnr"])
            if ev["type"] != "progress":
                continue
            now = time.monotonic()
            if not warm and ev["step"] > 0:  # the trainer runs: one preview to warm the renderer up
                warm = True
                if ratio is None:
                    t_start = now
                else:
                    ws.send(json.dumps({**request, "ratio": 0.5}))
            if ev["type"] == "progress" and t_start is None and warm and warmed:
                t_start = now
                ws.send(json.dumps(request))
            if t_start is not None:
                progress.append((now, ev["step"]))
                shares.append(ev.get("render_share", 0.0))
                if now - t_start > seconds:
                    break
    with srv.client() as c:
        c.post(f"/api/jobs/{job['id']}/cancel")
        wait_job(c, job["id"], timeout=120)
    (t0, s0), (t1, s1) = progress[0], progress[-1]
    return {"ratio": ratio, "steps_per_s": (s1 - s0) / (t1 - t0), "frames": frames, "fps": frames / (t1 - t0),
            "share": render_s / (t1 - t0), "reported": shares[-1] if shares else 0.0,
            "render_s": render_s / frames if frames else None, "psnr": psnrs[-1] if psnrs else None}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="measurement per condition")
    ap.add_argument("--preset", default="fast")
    ap.add_argument("--size", type=int, default=256, help="preview width (square, or the photo's aspect with --view)")
    ap.add_argument("--scene", type=Path, help="a posed scene directory (default: the lego sample)")
    ap.add_argument("--downscale", type=int, default=1, help="training downscale of the scene")
    ap.add_argument("--view", action="store_true", help="previews at the first training photo's camera")
    ap.add_argument("--ratios", default="0.9,0.8,0.5", help="train : render ratios to measure")
    ap.add_argument("--user-threads", action="store_true", help="the worker with torch's threads, as hnerf serve runs")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args()
    scene = args.scene or LEGO

    import shutil
    import zipfile

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        zpath = tmp / "scene.zip"
        with zipfile.ZipFile(zpath, "w") as z:
            for f in sorted(scene.rglob("*")):
                if f.is_file() and f.suffix.lower() in (".json", ".png", ".jpg", ".jpeg", ".npy", ".npz", ".txt"):
                    z.write(f, f"scene/{f.relative_to(scene)}")
        # one worker; one torch thread as the tests run it, or torch's own as a user's hnerf serve
        srv = Server(tmp / "data", defaults=args.user_threads).start()
        try:
            with srv.client() as c:
                pid = make_project(c, "bench")
                with open(zpath, "rb") as f:
                    r = c.post(f"/api/projects/{pid}/uploads", files=[("files", ("scene.zip", f, "application/zip"))])
                    r.raise_for_status()
                jid = c.post(f"/api/projects/{pid}/jobs", json={"kind": "process"}).json()["id"]
                wait_job(c, jid, timeout=600)
                view = c.get(f"/api/projects/{pid}/views").json()["views"][0] if args.view else None
            ratios = [None, *(float(x) for x in args.ratios.split(","))]
            rows = [measure(srv, pid, r, args.seconds, args.preset, args.size, args.downscale, view) for r in ratios]
        finally:
            srv.stop()
            shutil.rmtree(tmp / "data", ignore_errors=True)
    base = rows[0]["steps_per_s"]
    lines = ["| client | steps/s | vs. no client | preview frames/s | s per frame | render s per frame | render share "
             "| share in the last event | bound 1 − r |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        who = "no preview client" if r["ratio"] is None else f"previews back to back, ratio {r['ratio']}"
        bound = "–" if r["ratio"] is None else f"{1 - r['ratio']:.2f}"
        per = f"{1 / r['fps']:.2f}" if r["fps"] else "–"
        rs = "–" if r["render_s"] is None else f"{r['render_s']:.2f}"
        lines.append(f"| {who} | {r['steps_per_s']:.1f} | {r['steps_per_s'] / base:.2f} | {r['fps']:.2f} | {per} | {rs} | "
                     f"{r['share']:.2f} | {r['reported']:.2f} | {bound} |")
    what = "the lego sample (100×100)" if args.scene is None else f"the capture `{args.scene.name}` at 1/{args.downscale}"
    cam = "the first training photo's camera" if args.view else "an orbit camera"
    threads = "torch's threads" if args.user_threads else "1 torch thread"
    md = (f"Training job on {what} (preset `{args.preset}`), one worker ({threads}), "
          f"{args.size} px wide RGB previews of the continuous model from {cam}, requested back to back "
          f"over the job's WebSocket; {args.seconds:.0f} s measured per condition after one warm-up preview; "
          "render share = seconds the worker spent rendering (its `render_seconds`) / wall seconds. "
          f"2 shared CPU cores (load from other work: {os.getloadavg()[0]:.1f}). "
          "Command: `.venv/bin/python benchmarks/server_bench.py`.\n\n" + "\n".join(lines))
    print(md)
    if not args.no_write:
        update_section("server", md, "Platform server: training with live previews")
    ok = all(math.isfinite(r["steps_per_s"]) for r in rows)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
