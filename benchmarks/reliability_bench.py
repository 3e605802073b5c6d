"""Reliability and security figures: load held, faults survived, bad inputs tried, nothing lost.

Real processes throughout (``hnerf serve --workers 0`` + ``hnerf worker`` subprocesses started,
killed with SIGKILL and started again by this script; tiny training on samples/lego_100):

- **faults**: kill -9 of a worker at random moments of every stage (process, train, bake,
  evaluate, render) and of the web process (during uploads and jobs); Redis restarted under a
  running job; the data dir's disk filling up (a real tmpfs) during an upload and a checkpoint;
  a truncated checkpoint and asset. After each, an audit (reliability/audit.py): every job done or
  failed with a reason, none stuck, duplicated or lost; stored files whole; ``PRAGMA
  integrity_check`` ok; the server answers;
- **bad inputs**: schemathesis over the whole API (token on, a worker taking its jobs, the OpenAPI
  links for its stateful phase) and hypothesis over the data loaders (reliability/fuzz.py);
- **load** (full mode): locust, 20 users uploading 40 photos each and polling while two workers
  train; p50 / p99 per endpoint, errors, training steps/s against an idle server in the same run.

``--short`` is the CI mode (tests/benchmarks/test_reliability_short.py runs it, about a minute):
two worker kills in training and one server kill during an upload, the disk-full upload on a
tmpfs, a schemathesis run with a fixed seed and example budget, a small hypothesis budget; it
writes nothing unless ``--write``. The full mode writes the ``reliability`` section of
benchmarks/results.md.

    .venv/bin/python benchmarks/reliability_bench.py [--short] [--seed 0] [--kills 30] [--write]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import httpx

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from reliability import faults  # noqa: E402
from reliability.audit import audit, wait_settled  # noqa: E402
from reliability.fuzz import SPEC_5XX, Fuzzed, anonymous_writes, hypothesis_loaders, schemathesis_run  # noqa: E402
from reliability.harness import FUZZER, Platform  # noqa: E402
from results import update_section  # noqa: E402

TOKEN = "reliability-bench-token"


def disk_full_upload_inprocess(root: Path) -> faults.Tried:
    """The disk-full upload of the short mode: the real app in this process on a 3 MB tmpfs."""
    from fastapi.testclient import TestClient

    from heritage_nerf.server.app import create_app
    from heritage_nerf.server.config import Quotas, ServerConfig

    t = faults.Tried("disk full during upload")
    with faults.small_disk(root / "sdisk", 3) as disk:
        if disk is None:
            t.notes.append("skipped: cannot mount a tmpfs here (needs root)")
            return t
        # an open server answers only to its own names (server/auth.host_allowed)
        with TestClient(create_app(ServerConfig(data_dir=disk / "data", quotas=Quotas(min_free_bytes=0))),
                        base_url="http://localhost") as c:
            pid = c.post("/api/projects", json={"title": "full"}).json()["id"]
            big = faults.photo(1, 128) + bytes(4 << 20)
            r = c.post(f"/api/projects/{pid}/uploads", files=[("files", ("big.jpg", big, "image/jpeg"))])
            t.times += 1
            a = audit(disk / "data", c, [])
            if r.status_code != 503 or c.get(f"/api/projects/{pid}/uploads").json()["files"]:
                a.bad(f"upload on a full disk: {r.status_code} {r.text[:120]}")
            ok = c.post(f"/api/projects/{pid}/uploads", files=[("files", ("s.jpg", faults.photo(2), "image/jpeg"))])
            if ok.status_code != 200:
                a.bad("a small upload after the refusal failed")
            t.add(a, times=0)
    return t


def fuzz_loaders(root: Path, examples: int, seed: int) -> list[Fuzzed]:
    from fastapi.testclient import TestClient

    from heritage_nerf.server.app import create_app
    from heritage_nerf.server.config import Quotas, ServerConfig

    d = root / "fuzzdata"
    cfg = ServerConfig(data_dir=d, quotas=Quotas(uploads_per_minute=0, min_free_bytes=0))
    with TestClient(create_app(cfg), raise_server_exceptions=False, base_url="http://localhost") as c:
        return hypothesis_loaders(c, d, examples, seed)


T0 = time.monotonic()


def mark(what: str) -> None:
    print(f"[{time.monotonic() - T0:5.0f} s] {what}", flush=True)


def short(root: Path, seed: int) -> dict:
    """The CI mode: 3 kill -9s, the disk-full upload, schemathesis with a fixed seed and budget."""
    rng = random.Random(seed)
    tried: list[faults.Tried] = []
    tried.append(disk_full_upload_inprocess(root))
    mark("disk full")
    pf = Platform(root / "data", workers=1, token=TOKEN, extra=["--min-free-gb", "0"]).start()
    mark("platform up")
    try:
        with pf.client() as c:
            pid = faults.scene_project(c, "short")
        body = {"kind": "train", "preset": "tiny", "steps": 120, "downscale": 4}
        kt, jids = faults.kill_workers_in_stages(pf, rng, ("train", "train"), job=body, settle=None, pid=pid)
        mark("worker kills")
        tried.append(faults.kill_server_during_upload(pf, rng, photos=12))
        mark("server kill")
        fz = fuzz_api(pf, root, seed, pid, jids[-1], [(2, 12, "fuzzing,stateful")], (20, 6), anonymous=(2, 12))
        mark("schemathesis")
        with pf.client() as c:
            wait_settled(c, jids, 120)
            kt.add(audit(pf.data_dir, c, jids), times=0)
        tried.insert(0, kt)
        mark("settled")
    finally:
        pf.stop()
    return {"tried": [asdict(t) for t in tried], "fuzz": [asdict(f) for f in fz]}


def fuzz_api(pf: Platform, root: Path, seed: int, pid: str, jid: str, runs: list[tuple[int, float, str]],
             spec: tuple[int, float], anonymous: tuple[int, float]) -> list[Fuzzed]:
    """schemathesis on the running platform: ``runs`` (examples, seconds, phases) over the whole
    API, then oEmbed against its documented statuses (``spec``: examples, seconds).

    With the server token: as that token. With accounts on: logged in as an editor (its session
    cookie and this server's Origin, as the app's requests carry them), then the same again with no
    credential at all (``anonymous``: examples, seconds, every phase), then every write route called
    anonymously on ``pid`` / ``jid`` (:func:`~reliability.fuzz.anonymous_writes`)."""
    if not pf.accounts:
        cred: dict = {"token": TOKEN}
    else:
        cookie = pf.login(FUZZER)
        schema = root / "openapi.json"  # an anonymous caller may not read it: fetched logged in
        schema.write_text(httpx.get(f"{pf.server.url}/openapi.json", cookies={"hnerf_session": cookie}).text)
        cred = {"token": None, "schema": schema, "who": "an editor's login cookie",
                "headers": [f"Cookie: hnerf_session={cookie}", f"Origin: {pf.server.url}"]}
    out = []
    for n, secs, phases in runs:
        f = schemathesis_run(pf.server.url, seed=seed, max_examples=n, max_time=secs, out=root, phases=phases, **cred)
        if phases == "stateful":
            f.what += ", stateful phase alone (links)"
        out.append(f)
    out.append(schemathesis_run(pf.server.url, seed=seed, max_examples=spec[0], max_time=spec[1], out=root,
                                phases="coverage,fuzzing", only=SPEC_5XX, **cred))
    if pf.accounts:
        out.append(schemathesis_run(pf.server.url, None, seed, anonymous[0], anonymous[1], root,
                                    who="anonymous: no credential", schema=cred["schema"]))
        out.append(anonymous_writes(pf.server.url, json.loads(cred["schema"].read_text()), pf.data_dir,
                                    {"pid": pid, "jid": jid}))
    return out


def _merge(into: faults.Tried, t: faults.Tried) -> None:
    into.times += t.times
    into.jobs, into.done, into.failed_clearly, into.lost = (into.jobs + t.jobs, into.done + t.done,
                                                           into.failed_clearly + t.failed_clearly, into.lost + t.lost)
    into.notes += t.notes


def _guarded(what: str, fn, *args):
    """``fn(*args)``, or a row saying the scenario itself broke (counted as lost: it must not)."""
    try:
        return fn(*args)
    except Exception as e:  # noqa: BLE001
        import traceback

        traceback.print_exc()
        t = faults.Tried(what)
        t.lost, t.notes = 1, [f"the scenario broke: {type(e).__name__}: {str(e)[:200]}"]
        return t


def full(root: Path, seed: int, kills: int, users: int, photos: int, load_seconds: float,
         progress: Path | None) -> dict:
    """Every scenario (see the module docstring); ``progress``: the figures so far, after each."""
    rng = random.Random(seed)
    out: dict = {"tried": [], "fuzz": []}

    def keep(rows):
        rows = rows if isinstance(rows, list) else [rows]
        out["tried"] += [asdict(t) for t in rows]
        for t in rows:
            mark(f"{t.what}: {t.times} times, lost {t.lost} {t.notes[:2]}")
        if progress:
            progress.write_text(json.dumps(out, indent=1))

    keep(_guarded("disk full", faults.disk_full, root / "disk", rng))
    keep(_guarded("Redis restarted under a running job", faults.redis_restart, root / "redis", rng))
    from reliability.load import run_load

    try:
        out["load"] = asdict(run_load(root / "load", users=users, photos=photos, seconds=load_seconds))
    except Exception as e:  # noqa: BLE001
        import traceback

        traceback.print_exc()
        out["load_error"] = f"{type(e).__name__}: {e}"
    mark(f"load: {json.dumps(out.get('load') or out.get('load_error'))[:400]}")

    pf = Platform(root / "data", workers=1, token=TOKEN, extra=["--min-free-gb", "0"]).start()
    try:
        keep(_guarded("truncated files", faults.corrupt_files, pf, rng))
        server_kills = max(2, kills // 6)
        kw = faults.Tried("kill -9 worker at random moments of every stage")
        while kw.times < kills - server_kills:
            left = kills - server_kills - kw.times
            t = _guarded("kill -9 worker", lambda: faults.kill_workers_in_stages(pf, rng, faults.STAGES[:left])[0])
            _merge(kw, t)
            mark(f"worker kills so far: {kw.times} (lost {kw.lost})")
            if t.times == 0:
                break
        keep(kw)
        ks = faults.Tried("kill -9 server during uploads and jobs")
        for i in range(server_kills):
            if i % 2 == 0:
                t = _guarded("kill -9 server", faults.kill_server_during_upload, pf, rng)
            else:
                stage = rng.choice(["train", "bake"])
                t = _guarded("kill -9 server", lambda: faults.kill_server_during_job(pf, rng, stage)[0])
            _merge(ks, t)
        keep(ks)
        out["fuzz"] += fuzz_full_api(pf, root, seed)
        mark("schemathesis")
    finally:
        pf.stop()
    out["fuzz"] += [asdict(f) for f in fuzz_loaders(root, 150, seed)]
    mark("hypothesis")
    return out


def fuzz_full_api(pf: Platform, root: Path, seed: int) -> list[dict]:
    """The full mode's schemathesis runs (and, with accounts, the anonymous ones) on ``pf``."""
    with pf.client() as c:
        pid = faults.scene_project(c, "fuzz ids")
        jid = c.post(f"/api/projects/{pid}/jobs", json={"kind": "train", "preset": "tiny", "steps": 30,
                                                        "downscale": 4}).json()["id"]
        wait_settled(c, [jid], 300)
    whole = [(30, 240, "examples,coverage,fuzzing,stateful"), (30, 150, "stateful")]
    return [asdict(f) for f in fuzz_api(pf, root, seed, pid, jid, whole, (200, 60), anonymous=(30, 180))]


def fuzz_all(root: Path, seed: int) -> list[dict]:
    """``--rerun fuzz``: the full mode's fuzzers alone, on a platform of their own."""
    pf = Platform(root / "fdata", workers=1, token=TOKEN, extra=["--min-free-gb", "0"]).start()
    try:
        out = fuzz_full_api(pf, root, seed)
    finally:
        pf.stop()
    return out + [asdict(f) for f in fuzz_loaders(root, 150, seed)]


SECTIONS = {False: ("reliability", "Reliability: load held, faults survived, bad inputs tried"),
            True: ("reliability-accounts", "Reliability with accounts on: the same faults as an editor, "
                                           "the API fuzzed logged in and anonymously")}
"""results.md's section of a run with the server token / with accounts (``--accounts``)."""


def table(res: dict, mode: str, seconds: float, load_avg: float) -> str:
    rows = ["| tried | times | jobs | done | failed with a reason | lost |", "|---|---|---|---|---|---|"]
    for t in res["tried"]:
        rows.append(f"| {t['what']} | {t['times']} | {t['jobs']} | {t['done']} | {t['failed_clearly']} | "
                    f"**{t['lost']}** |")
    total_kills = sum(t["times"] for t in res["tried"] if t["what"].startswith("kill -9"))
    md = [f"Mode `{mode}`, {seconds / 60:.1f} min on 2 shared CPU cores (load average {load_avg:.1f}: other "
          "work ran beside it). Command: `.venv/bin/python benchmarks/reliability_bench.py"
          + (" --short" if mode.startswith("short") else "") + (" --accounts" if "accounts" in mode else "")
          + "`.", "",
          f"### Faults ({total_kills} kill -9 in all)", "", *rows, "",
          "_lost_ = jobs stuck (queued / running at the end), missing or ended twice, artifacts recorded twice, "
          "stored files missing or not what was sent, a failed `PRAGMA integrity_check`, or the server not "
          "answering. _failed with a reason_: the job's error says what happened (expected for the corrupted "
          "files and the full disk)."]
    notes = [f"- {t['what']}: {'; '.join(dict.fromkeys(t['notes']))[:400]}" for t in res["tried"] if t["notes"]]
    if notes:
        md += ["", *notes]
    md += ["", "### Bad inputs", "", "| fuzzer | cases | broke the rule (5xx, traceback, path, stored) |",
           "|---|---|---|"]
    for f in res["fuzz"]:
        md.append(f"| {f['what']} | {f['cases']} | **{f['bad']}** |")
    fnotes = [f"- {f['what']}: {'; '.join(f['notes'] + f['examples'])[:300]}" for f in res["fuzz"]
              if f["notes"] or f["examples"]]
    md += ["", *fnotes] if fnotes else []
    if "load_error" in res:
        md += ["", f"### Load: the run broke ({res['load_error'][:300]})"]
    if "load" in res:
        ld = res["load"]
        ratio = ld["loaded_steps_s"] / ld["idle_steps_s"] if ld["idle_steps_s"] else float("nan")
        md += ["", f"### Load ({ld['users']} locust users, {ld['photos']} photos each in batches of 10, "
               f"{ld['seconds']:.0f} s, two workers training)", "",
               f"Requests: {ld['requests']}, errors: **{ld['failures']}**. Training (two tiny jobs, summed): "
               f"{ld['idle_steps_s']:.2f} steps/s with an idle server, {ld['loaded_steps_s']:.2f} under load "
               f"(ratio **{ratio:.2f}**, measured in the same run; target ≥ 0.80).", "",
               "| endpoint | requests | errors | p50 ms | p99 ms |", "|---|---|---|---|---|"]
        for e in ld["endpoints"]:
            md.append(f"| {e['name']} | {e['n']} | {e['fail']} | {e['p50']:.0f} | {e['p99']:.0f} |")
        reads = [e["p99"] for e in ld["endpoints"] if e["name"].startswith("GET")]
        if reads:
            md += ["", f"Worst p99 of the reads (GET): **{max(reads):.0f} ms** (target < 500 ms)."]
        md += [f"- {n}" for n in ld["notes"]]
    return "\n".join(md)


def rerun(args) -> int:
    """``--rerun``: the named scenarios again on the current code, merged into ``--json``'s run."""
    res = json.loads(args.json.read_text())
    rng = random.Random(args.seed + 1)
    def corrupt(root: Path) -> list[faults.Tried]:
        pf = Platform(root / "cdata", workers=1, token=TOKEN, extra=["--min-free-gb", "0"]).start()
        try:
            return faults.corrupt_files(pf, rng)
        finally:
            pf.stop()

    parts = {"disk": lambda root: faults.disk_full(root / "disk", rng),
             "redis": lambda root: [faults.redis_restart(root / "redis", rng)], "corrupt": corrupt}
    stamp = time.strftime("%H:%M UTC", time.gmtime())
    if args.merge:
        other = json.loads(args.merge.read_text())
        names = {t["what"] for t in other.get("rerun", [])}
        res["tried"] = [r for r in res["tried"] if r["what"] not in names] + other.get("rerun", [])
        if "load" in other and args.rerun == "load":
            res["load"] = other["load"]
            res.pop("load_error", None)
        args.rerun = ""
    res.setdefault("rerun", [])
    with tempfile.TemporaryDirectory(prefix="hnerf-rel-") as tmp:
        for name in filter(None, args.rerun.split(",")):
            if name == "fuzz":  # every fuzzer again (after a change of the API): their rows replace the old ones
                res["fuzz"] = fuzz_all(Path(tmp), args.seed)
                for f in res["fuzz"]:
                    f["notes"].append(f"run again at {stamp} on the code of that time")
                mark("fuzz again: " + ", ".join(f"{f['what']}: {f['cases']} cases, {f['bad']} bad"
                                                for f in res["fuzz"]))
                continue
            if name == "load":
                from reliability.load import run_load

                res["load"] = asdict(run_load(Path(tmp) / "load", users=args.users, photos=args.photos,
                                              seconds=args.load_seconds))
                res["load"]["notes"].append(f"run at {stamp}, after the rest of the run (its first try broke in "
                                            "the bench's own setup)")
                res.pop("load_error", None)
                mark(f"load: {json.dumps(res['load'])[:300]}")
                continue
            for t in parts[name](Path(tmp)):
                old = [r for r in res["tried"] if r["what"] == t.what]
                t.notes.append(f"run again at {stamp} after the fix of the defect it found"
                               + (f" (first run: lost {old[0]['lost']}: {'; '.join(old[0]['notes'])[:200]})"
                                  if old else ""))
                res["tried"] = [r for r in res["tried"] if r["what"] != t.what] + [asdict(t)]
                res["rerun"] = [r for r in res["rerun"] if r["what"] != t.what] + [asdict(t)]
                mark(f"{t.what}: {t.times} times, lost {t.lost} {t.notes[:2]}")
    args.json.write_text(json.dumps(res, indent=1))
    # the table is the first run's: its length and load average, with the rows run again beside it
    md = table(res, "full" + (", accounts on" if args.accounts else ""), res.get("seconds", 0.0),
               res.get("load_avg", os.getloadavg()[0]))
    update_section(SECTIONS[args.accounts][0], md, SECTIONS[args.accounts][1])
    print(md)
    lost = sum(t["lost"] for t in res["tried"]) + sum(f["bad"] for f in res["fuzz"])
    return 1 if lost else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--short", action="store_true", help="the CI mode (about a minute)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--kills", type=int, default=30, help="kill -9s in all (full mode)")
    ap.add_argument("--users", type=int, default=20)
    ap.add_argument("--photos", type=int, default=40)
    ap.add_argument("--load-seconds", type=float, default=120)
    ap.add_argument("--write", action="store_true", help="write results.md (always in the full mode)")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures as JSON here")
    ap.add_argument("--merge", type=Path, default=None, help="with --rerun: take the rows (and the load) of "
                                                             "another --rerun's JSON instead of running them")
    ap.add_argument("--rerun", default="", help="load,disk,redis,corrupt,fuzz: run only these parts again (after a "
                                                "fix) and replace their figures in --json's run, then write the table")
    ap.add_argument("--accounts", action="store_true",
                    help="accounts on instead of the server token: accounts made with hnerf users before each server "
                         "starts, the faults run as an editor (its API token), schemathesis logged in and anonymous, "
                         "every write route called anonymously; writes the reliability-accounts section")
    args = ap.parse_args(argv)
    Platform.accounts_default = args.accounts
    if args.rerun:
        return rerun(args)
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="hnerf-rel-") as tmp:
        root = Path(tmp)
        res = short(root, args.seed) if args.short else full(root, args.seed, args.kills, args.users, args.photos,
                                                             args.load_seconds, args.json)
    seconds = time.monotonic() - t0
    lost = sum(t["lost"] for t in res["tried"]) + sum(f["bad"] for f in res["fuzz"])
    mode = ("short" if args.short else "full") + (", accounts on" if args.accounts else "")
    md = table(res, mode, seconds, os.getloadavg()[0])
    print(md)
    if args.json:
        args.json.write_text(json.dumps({**res, "seconds": seconds, "lost": lost, "load_avg": os.getloadavg()[0]},
                                        indent=1))
    if args.write or not args.short:
        update_section(SECTIONS[args.accounts][0], md, SECTIONS[args.accounts][1])
    print(f"\nlost / broken: {lost} ({seconds:.0f} s)")
    return 1 if lost else 0


if __name__ == "__main__":
    sys.exit(main())
