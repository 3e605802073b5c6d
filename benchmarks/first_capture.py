"""The first real capture, as a user meets it: the platform's pipeline at its defaults, per stage.

Starts ``hnerf serve`` (one worker, the SQLite queue, every other setting at its default) on a
fresh data dir, creates a project, uploads the photos one request per file (as the web app
does), starts a ``pipeline`` job with nothing but ``{"kind": "pipeline"}`` -- the form's defaults
-- and follows the job's event log until it ends or ``--timeout-min`` passes (then it is
cancelled and the row says how far it got). Seconds per stage come from the job's own ``stage``
and ``state`` events. Held-out PSNR / SSIM / LPIPS: the job's ``evaluate`` stage when it has one,
else ``hnerf eval --asset`` on the scene's test split (1 in 8 photos, never trained on).

With ``--browser`` (the default) headless Chromium has the job page open for the whole job, as
a new user's browser would. With ``--cli`` (the default) the same processed scene is then
trained by ``hnerf train`` with the job's preset, minutes and downscale, baked by ``hnerf bake``,
and both assets are scored by the same ``hnerf eval --asset --split test``: the row pair has
the platform's and the command line's steps per second and held-out PSNR side by side, from
one run (each alone on the machine: the command line starts once the job and its video are
done and the server is stopped).

``--src DIR`` runs another checkout's code (its ``src`` on ``PYTHONPATH``): that is how the
"before" rows were measured, on the commit before this work. Each run is stored in
``benchmarks/first_capture.json`` (by scene and label) and the ``first-capture`` section of
``benchmarks/results.md`` is rewritten from all stored runs.

    .venv/bin/python benchmarks/first_capture.py --scene sceaux [--label after] [--timeout-min 40]
    .venv/bin/python benchmarks/first_capture.py --scene fox --label before --src /work/wt-before/src
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))

from results import update_section  # noqa: E402

SHARED = REPO.parent / "shared" / "datasets"
SCENES = {
    "sceaux": ("sceaux_castle/images", "*.JPG", "sceaux castle, 11 photos 2832×2128 (shared `sceaux_castle`)"),
    "fox": ("instant_ngp_fox/fox/images", "*.jpg", "fox, 50 photos 1080×1920 (shared `instant_ngp_fox`, poses not used)"),
}
STORE = HERE / "first_capture.json"
STAGES = ("process", "train", "bake", "evaluate", "render")


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(data: Path, src: Path | None, log: Path) -> tuple[subprocess.Popen, str]:
    import httpx

    port = free_port()
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src)
    proc = subprocess.Popen([sys.executable, "-m", "heritage_nerf.cli.main", "serve", "--data-dir", str(data),
                             "--port", str(port)], stdout=open(log, "w"), stderr=subprocess.STDOUT, env=env)
    url = f"http://127.0.0.1:{port}"
    for _ in range(300):
        try:
            if httpx.get(url + "/api/health", timeout=5).json().get("workers", 0) >= 1:
                return proc, url
        except (httpx.HTTPError, ValueError):
            pass
        if proc.poll() is not None:
            raise SystemExit(f"hnerf serve exited: {log.read_text()[-2000:]}")
        time.sleep(0.5)
    raise SystemExit("hnerf serve did not come up")


def read_events(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            continue
    return out


def stage_seconds(events: list[dict], t_end: float) -> dict:
    """Seconds per pipeline stage from the ``stage`` events (a stage ends where the next begins)."""
    starts = [(e["stage"], e["time"]) for e in events if e.get("type") == "stage"]
    out = {}
    for i, (name, t) in enumerate(starts):
        end = starts[i + 1][1] if i + 1 < len(starts) else t_end
        out[name] = round(out.get(name, 0.0) + end - t, 1)
    return out


def progress_coverage(events: list[dict]) -> dict:
    """Per stage: whether some ``job_progress`` event gave it a fraction and an ETA (a number)."""
    cov: dict[str, dict] = {}
    for e in events:
        if e.get("type") != "job_progress":
            continue
        stage = str(e.get("stage", "")).split(":")[0]
        c = cov.setdefault(stage, {"fraction": False, "eta": False})
        frac = e.get("stage_fraction", e.get("fraction"))
        c["fraction"] |= isinstance(frac, (int, float)) and 0 < frac <= 1
        eta = e.get("stage_eta", e.get("eta"))
        c["eta"] |= isinstance(eta, (int, float))
    return cov


def held_out(data: Path, job: dict, src: Path | None) -> dict | None:
    """The job's own evaluation, else ``hnerf eval --asset`` on the test split."""
    ev = (job.get("result") or {}).get("stages", {}).get("evaluate")
    if ev and ev.get("metrics"):
        return {**ev["metrics"], "views": ev.get("views"), "source": "job"}
    asset = data / "jobs" / job["id"] / "asset"
    if not (asset / "manifest.json").is_file():
        return None
    return eval_asset(asset, src)


def wait_job(c, jid: str, deadline: float) -> tuple[dict, bool]:
    """Poll ``/api/jobs/{jid}`` every 2 s until it ends or ``time.monotonic()`` passes
    ``deadline``; returns ``(job, ended)``."""
    while True:
        job = c.get(f"/api/jobs/{jid}").json()
        if job["state"] in ("done", "failed", "cancelled"):
            return job, True
        if time.monotonic() >= deadline:
            return job, False
        time.sleep(2)


def open_browser(url: str):
    """Headless Chromium on ``url`` (the job page); returns a closer, or None without playwright."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return None
    pw = sync_playwright().start()
    br = pw.chromium.launch(executable_path=os.environ.get("HNERF_CHROMIUM", "/usr/bin/chromium"),
                            args=["--use-angle=swiftshader", "--enable-unsafe-swiftshader"])
    page = br.new_page(viewport={"width": 1280, "height": 800})
    page.goto(url)

    def close() -> None:
        br.close()
        pw.stop()
    return close


def eval_asset(asset: Path, src: Path | None, data: Path | None = None) -> dict:
    """``hnerf eval --asset ASSET --split test --json``: the baked asset on the held-out photos
    (of ``data``; default the scene it was baked from)."""
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src)
    extra = ["--data", str(data)] if data is not None else []
    r = subprocess.run([sys.executable, "-m", "heritage_nerf.cli.main", "eval", "--asset", str(asset),
                        "--split", "test", "--json", *extra], capture_output=True, text=True, env=env)
    if r.returncode != 0:
        return {"error": r.stderr.strip()[-300:]}
    d = json.loads(r.stdout)
    m = d.get("baked", d)
    return {"psnr": m.get("psnr"), "ssim": m.get("ssim"), "lpips": m.get("lpips"), "views": d.get("views"),
            "source": "hnerf eval --asset"}


def run_cli(scene_dir: Path, train: dict, minutes: float, tmp: Path, src: Path | None) -> dict:
    """``hnerf train`` + ``hnerf bake`` on the job's processed scene with the job's settings."""
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src)
    run, asset = tmp / "cli-run", tmp / "cli-asset"
    hnerf = [sys.executable, "-m", "heritage_nerf.cli.main"]
    t0 = time.time()
    subprocess.run([*hnerf, "train", "--data", str(scene_dir), "--out", str(run), "--preset", str(train["preset"]),
                    "--minutes", str(minutes), "--downscale", str(train["downscale"])], check=True, env=env,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t_train = time.time() - t0
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    fin = [r for r in rows if r.get("event") == "finished"][-1]
    t1 = time.time()
    subprocess.run([*hnerf, "bake", "--run", str(run), "--out", str(asset)], check=True, env=env,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return {"steps": int(fin["step"]), "train_elapsed": float(fin["elapsed"]), "train_wall_s": round(t_train, 1),
            "bake_s": round(time.time() - t1, 1), "held_out": eval_asset(asset, src)}


def run_one(scene: str, label: str, src: Path | None, timeout_min: float, keep: bool, browser: bool = True,
            cli: bool = True) -> dict:
    import httpx

    folder, pattern, _ = SCENES[scene]
    photos = sorted((SHARED / folder).glob(pattern))
    if not photos:
        raise SystemExit(f"{SHARED / folder}: no photos (the shared datasets are needed)")
    tmp = Path(tempfile.mkdtemp(prefix=f"first-capture-{scene}-"))
    data = tmp / "data"
    proc, url = start_server(data, src, tmp / "serve.log")
    done, train = False, {}
    row = {"scene": scene, "label": label, "photos": len(photos), "date": time.strftime("%Y-%m-%d %H:%M"),
           "commit": _commit(src), "load_before": os.getloadavg()[0]}
    try:
        c = httpx.Client(base_url=url, timeout=120)
        pid = c.post("/api/projects", json={"title": f"first capture: {scene}"}).json()["id"]
        t_up = time.monotonic()
        for p in photos:
            with open(p, "rb") as f:
                r = c.post(f"/api/projects/{pid}/uploads", files=[("files", (p.name, f, "image/jpeg"))])
            r.raise_for_status()
        row["upload_s"] = round(time.monotonic() - t_up, 1)
        job = c.post(f"/api/projects/{pid}/jobs", json={"kind": "pipeline"}).json()
        row["job_id"] = job["id"]
        events_path = data / "jobs" / job["id"] / "events.jsonl"
        t0 = time.time()
        deadline = time.monotonic() + 60 * timeout_min
        close = open_browser(f"{url}/#/jobs/{job['id']}") if browser else None
        row["browser"] = close is not None
        try:
            job, _ = wait_job(c, job["id"], deadline)
        finally:
            if close is not None:
                close()
        finished = job["state"] in ("done", "failed", "cancelled")
        t_end = time.time()
        if not finished:
            row["stopped_at"] = dict(job.get("progress") or {})
            c.post(f"/api/jobs/{job['id']}/cancel")
        events = read_events(events_path)
        row.update(state=job["state"] if finished else "timeout", error=job.get("error"),
                   total_s=round(t_end - t0, 1), stages=stage_seconds(events, t_end),
                   coverage=progress_coverage(events), plan=(job.get("result") or {}).get("plan"))
        train = (job.get("result") or {}).get("stages", {}).get("train", {})
        row["train_steps"] = train.get("step")
        row["train_elapsed"] = train.get("elapsed")
        row["train_preset"], row["train_downscale"] = train.get("preset"), train.get("downscale")
        row["train_minutes"] = ((row.get("plan") or {}).get("training") or {}).get("minutes")
        row["train_scene"] = train.get("scene")
        video_id = (job.get("result") or {}).get("video_job")
        if video_id:  # the orbit video follows as a render job of its own: the viewer is already open
            video, _ = wait_job(c, video_id, deadline)
            v_end = time.time()
            v_events = read_events(data / "jobs" / video_id / "events.jsonl")
            row["stages"].update(stage_seconds(v_events, v_end))
            row["video"] = {"state": video["state"], "ready_after_s": round(v_end - t0, 1),
                            "planned_s": ((video.get("result") or {}).get("plan") or {}).get("estimates", {})
                            .get("render")}
        row["held_out"] = held_out(data, job, src) if finished and job["state"] == "done" else None
        done = finished and job["state"] == "done"
        if done:  # the same scoring as the command line's asset below
            row["held_out_all"] = eval_asset(data / "jobs" / job["id"] / "asset", src)
        row["load_after"] = os.getloadavg()[0]
    finally:
        proc.send_signal(2)
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            proc.kill()
    try:
        if cli and done and train.get("scene") and row["train_minutes"]:
            row["cli"] = run_cli(data / train["scene"], train, float(row["train_minutes"]), tmp, src)
    finally:
        if not keep:
            shutil.rmtree(tmp, ignore_errors=True)
    return row


def _commit(src: Path | None) -> str:
    where = (src.parent if src is not None else REPO)
    r = subprocess.run(["git", "-C", str(where), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return r.stdout.strip() or "?"


def fmt_row(r: dict) -> str:
    st = r.get("stages", {})
    cells = []
    for s in STAGES:
        v = st.get(s)
        cells.append("–" if v is None else f"{v:.0f}")
    state = r.get("state")
    total = f"{r['total_s']:.0f}" if r.get("total_s") is not None else "–"
    if state == "timeout":
        at = r.get("stopped_at", {})
        total = f"> {r['total_s']:.0f} (stopped in {at.get('stage', '?')} at {100 * (at.get('fraction') or 0):.0f} %)"
    elif state != "done":
        total = f"{total} ({state}: {str(r.get('error'))[:60]})"
    h = r.get("held_out") or {}
    metrics = "–" if h.get("psnr") is None else f"{h['psnr']:.2f} / {h.get('ssim') or 0:.3f} / {h.get('lpips') or 0:.3f}"
    plan = r.get("plan") or {}
    tr, cap = plan.get("training") or {}, plan.get("capture") or {}
    chosen = "form defaults (fast, 5 min, downscale 1, 1600 px)" if not plan else (
        f"{tr.get('preset')}, {tr.get('minutes') or 0:.1f} min, downscale {tr.get('downscale')}, "
        f"{cap.get('max_size')} px, budget {plan.get('budget_minutes') or 0:.1f} min")
    return (f"| {r['scene']} ({r['photos']}) | {r['label']} ({r.get('commit')}) | {chosen} | " + " | ".join(cells)
            + f" | {total} | {r.get('train_steps') or '–'} | {metrics} | {r.get('load_before', 0):.1f} |")


def side_row(r: dict) -> str:
    """The platform's and the command line's training speed and asset, side by side."""
    c = r["cli"]
    job_rate = (r.get("train_steps") or 0) / max(r.get("train_elapsed") or 1e-9, 1e-9)
    cli_rate = c["steps"] / max(c["train_elapsed"], 1e-9)
    pj, pc = (r.get("held_out_all") or {}).get("psnr"), (c.get("held_out") or {}).get("psnr")
    diff = "–" if pj is None or pc is None else f"{pj - pc:+.2f} dB"
    video = (r.get("video") or {}).get("ready_after_s")
    watched = ", browser" if r.get("browser") else ""
    video_s = "–" if video is None else f"{video:.0f}"
    return (f"| {r['scene']} ({r['photos']}) | {r['label']} ({r.get('commit')}){watched} "
            f"| {r.get('total_s', 0):.0f} | {video_s} | {job_rate:.2f} | {cli_rate:.2f} "
            f"| {job_rate / max(cli_rate, 1e-9):.2f} | {'–' if pj is None else f'{pj:.2f}'} "
            f"| {'–' if pc is None else f'{pc:.2f}'} | {diff} |")


def write_section(runs: list[dict]) -> None:
    head = ("| scene (photos) | code | chosen | capture s | training s | bake s | evaluation s | video s | total s "
            "| steps | held-out PSNR / SSIM / LPIPS | load at start |\n|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = [fmt_row(r) for r in sorted(runs, key=lambda r: (r["scene"], r["label"] != "before", r["date"]))]
    notes = [
        "`hnerf serve` at its defaults, one worker; photos uploaded one request per file; a pipeline job "
        "with only `{\"kind\": \"pipeline\"}` (the form's defaults). Command: "
        "`.venv/bin/python benchmarks/first_capture.py --scene sceaux|fox [--label before --src OLD/src]`.",
        "Seconds per stage from the job's `stage` / `state` events. Held-out metrics on the photos the "
        "capture held out (1 in 8, sorted by name), never trained on; for `before` runs with "
        "`hnerf eval --asset --split test` when the bake finished.",
        "`before` was measured on the project's 2-core CPU while other engineers' training benchmarks ran "
        "(the load column), every process at `nice -n 19`: its stage times that have no wall-clock budget "
        "(capture, bake, evaluation, video) are pessimistic. `after` rows ran alone on the machine.",
    ]
    side = [side_row(r) for r in runs if r.get("cli")]
    if side:
        notes.append("Platform against the command line (`--cli`, the default): after the job, its video and the "
                     "server are done, the job's processed scene is trained by `hnerf train` with the job's preset, "
                     "minutes and downscale and baked by `hnerf bake`; both assets are scored by the same `hnerf eval "
                     "--asset --split test`. Steps per second are the trainer's own (steps / its elapsed seconds). "
                     "`browser`: headless Chromium had the job page open for the whole job.")
    body = head + "\n" + "\n".join(rows)
    if side:
        body += ("\n\n| scene | code | job: done after s | video ready after s | job steps / s | CLI steps / s "
                 "| job of CLI | job asset PSNR | CLI asset PSNR | difference |\n"
                 "|---|---|---|---|---|---|---|---|---|---|\n" + "\n".join(side))
    update_section("first-capture", body + "\n\n" + "\n".join(f"- {n}" for n in notes),
                   "First capture: the pipeline at its defaults, per stage")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", choices=sorted(SCENES), required=True)
    ap.add_argument("--label", default="after", help="the row's label (before / after)")
    ap.add_argument("--src", type=Path, help="another checkout's src/ to run (PYTHONPATH)")
    ap.add_argument("--timeout-min", type=float, default=45.0, help="cancel the job after this many minutes")
    ap.add_argument("--keep", action="store_true", help="keep the data dir (printed)")
    ap.add_argument("--no-browser", action="store_true", help="nobody watches the job page")
    ap.add_argument("--no-cli", action="store_true", help="skip the command-line comparison")
    ap.add_argument("--cli-after", type=Path, metavar="DATA_DIR",
                    help="only the command-line side, for the stored row of --scene/--label whose job data "
                         "dir was kept (--keep)")
    args = ap.parse_args(argv)
    if args.cli_after is not None:
        runs = json.loads(STORE.read_text())
        row = next(r for r in runs if r["scene"] == args.scene and r["label"] == args.label)
        plan = row.get("plan") or {}
        minutes = row.get("train_minutes") or (plan.get("training") or {}).get("minutes")
        train = {"preset": row["train_preset"], "downscale": row["train_downscale"]}
        scene = args.cli_after / (row.get("train_scene") or f"jobs/{row['job_id']}/scene")
        row["cli"] = run_cli(scene, train, float(minutes), Path(tempfile.mkdtemp(prefix="first-capture-cli-")),
                             args.src)
        STORE.write_text(json.dumps(runs, indent=2) + "\n")
        write_section(runs)
        print(json.dumps(row["cli"], indent=2))
        return 0
    row = run_one(args.scene, args.label, args.src, args.timeout_min, args.keep, browser=not args.no_browser,
                  cli=not args.no_cli)
    runs = json.loads(STORE.read_text()) if STORE.is_file() else []
    runs = [r for r in runs if not (r["scene"] == row["scene"] and r["label"] == row["label"])] + [row]
    STORE.write_text(json.dumps(runs, indent=2) + "\n")
    write_section(runs)
    print(json.dumps(row, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
