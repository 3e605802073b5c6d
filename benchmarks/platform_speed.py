"""Training speed on the platform against the command line, side by side in one run (issue 29).

The same processed scene (the shared castle, written by ``hnerf process``; default
``runs/bench-scenes/sceaux``, which ``real_bench.py`` makes) is trained for the same minutes at
the same downscale three ways, one after another, each alone on the machine:

- ``cli``: ``hnerf train --preset fast --minutes M --downscale 4``;
- ``job``: ``hnerf serve`` at its defaults (one worker, torch's threads), the scene uploaded as a
  posed-scene zip, a ``train`` job with the same settings, nobody watching;
- ``job+browser``: the same with headless Chromium on the job page for the whole training (live
  curves, progress, the preview the page asks for at the default train : render balance).

Steps per second are the trainer's own (steps / training seconds: held-out checks and checkpoint
writes excluded alike). The row goes to the ``platform-speed`` section of benchmarks/results.md.

    .venv/bin/python benchmarks/platform_speed.py [--minutes 2] [--scene DIR]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO / "tests" / "server"))

from results import update_section  # noqa: E402
from server_helpers import Server  # noqa: E402

MODES = ("cli", "job", "job+browser")


def scene_zip(scene: Path) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for f in sorted(scene.rglob("*")):
            if f.is_file() and "colmap" not in f.parts:
                z.write(f, f"scene/{f.relative_to(scene)}")
    return buf.getvalue()


def finished(metrics: Path) -> tuple[int, float]:
    rows = [json.loads(line) for line in metrics.read_text().splitlines()]
    fin = [r for r in rows if r["event"] == "finished"][-1]
    return int(fin["step"]), float(fin["elapsed"])


def run_cli(scene: Path, minutes: float, tmp: Path) -> dict:
    run = tmp / "cli"
    subprocess.run([sys.executable, "-m", "heritage_nerf.cli.main", "train", "--data", str(scene), "--out", str(run),
                    "--preset", "fast", "--minutes", str(minutes), "--downscale", "4"], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    steps, secs = finished(run / "metrics.jsonl")
    return {"steps": steps, "seconds": secs}


def run_job(scene: Path, minutes: float, tmp: Path, browser: bool) -> dict:
    srv = Server(tmp / ("data-browser" if browser else "data-job"), defaults=True).start()
    try:
        with srv.client() as c:
            pid = c.post("/api/projects", json={"title": "platform speed"}).json()["id"]
            files = [("files", ("scene.zip", scene_zip(scene), "application/zip"))]
            r = c.post(f"/api/projects/{pid}/uploads", files=files)
            if r.status_code != 200:
                raise SystemExit(f"upload refused: {r.text}")
            job = c.post(f"/api/projects/{pid}/jobs", json={"kind": "process"}).json()
            while c.get(f"/api/jobs/{job['id']}").json()["state"] in ("queued", "running"):
                time.sleep(0.5)
            job = c.post(f"/api/projects/{pid}/jobs", json={"kind": "train", "preset": "fast", "minutes": minutes,
                                                            "downscale": 4}).json()
            pw = br = None
            if browser:
                from playwright.sync_api import sync_playwright

                pw = sync_playwright().start()
                br = pw.chromium.launch(executable_path=os.environ.get("HNERF_CHROMIUM", "/usr/bin/chromium"),
                                        args=["--use-angle=swiftshader", "--enable-unsafe-swiftshader"])
                page = br.new_page(viewport={"width": 1280, "height": 800})
                page.goto(srv.url + f"/#/jobs/{job['id']}")
            try:
                while (job := c.get(f"/api/jobs/{job['id']}").json())["state"] in ("queued", "running"):
                    time.sleep(1.0)
            finally:
                if br is not None:
                    br.close()
                    pw.stop()
            if job["state"] != "done":
                raise SystemExit(f"the train job ended {job['state']}: {job['error']}")
            tr = job["result"]["stages"]["train"]
            return {"steps": int(tr["step"]), "seconds": float(tr["elapsed"]),
                    "preview_share": (tr.get("previews") or {}).get("render_share_total")}
    finally:
        srv.stop()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=2.0)
    ap.add_argument("--scene", type=Path, default=REPO / "runs" / "bench-scenes" / "sceaux")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    if not (args.scene / "transforms.json").is_file():
        raise SystemExit(f"{args.scene}: no processed scene (run benchmarks/real_bench.py --scenes sceaux first)")
    tmp = Path(tempfile.mkdtemp(prefix="platform-speed-"))
    rows = {}
    for mode in MODES:
        rows[mode] = run_cli(args.scene, args.minutes, tmp) if mode == "cli" else \
            run_job(args.scene, args.minutes, tmp, browser=mode == "job+browser")
        rows[mode]["steps_per_s"] = rows[mode]["steps"] / max(1e-9, rows[mode]["seconds"])
        print(mode, rows[mode], flush=True)
    cli = rows["cli"]["steps_per_s"]
    head = "| run | steps | training s | steps/s | of the CLI's | preview share |\n|---|---|---|---|---|---|"
    def share(r: dict) -> str:
        return "–" if r.get("preview_share") is None else f"{100 * r['preview_share']:.0f} %"

    lines = [f"| {m} | {r['steps']} | {r['seconds']:.0f} | {r['steps_per_s']:.2f} | {r['steps_per_s'] / cli:.2f} | "
             f"{share(r)} |" for m, r in rows.items()]
    notes = (f"The processed castle ({args.scene.name}), `fast`, {args.minutes:g} training minutes at downscale 4, "
             "one run of each, one after another on the 2-core CPU, nothing else running. Command: "
             f"`.venv/bin/python benchmarks/platform_speed.py --minutes {args.minutes:g}`. Short runs on this "
             "machine vary by up to a quarter between two identical runs: read one row as a screening.")
    if not args.no_write:
        update_section("platform-speed", head + "\n" + "\n".join(lines) + "\n\n" + notes,
                       "Platform training speed against the command line")
    print(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
