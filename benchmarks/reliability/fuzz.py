"""Bad inputs: schemathesis over the whole HTTP API from its OpenAPI schema (with the token, a
worker taking the jobs it creates, and the schema's links for its stateful phase), and hypothesis
over the data loaders behind the uploads and the job settings (``transforms.json``,
``poses_bounds.npy``, camera-path JSON, annotations, zips, image files).

The rule for every case: no 5xx, no traceback or server path in the answer, and a refused upload
stores nothing (no upload row, no staging folder left).
"""

from __future__ import annotations

import io
import json
import re
import sqlite3
import subprocess
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from reliability.harness import LEGO


@dataclass
class Fuzzed:
    """One fuzzer's count: cases tried, cases that broke the rule, and the first few of them."""

    what: str
    cases: int = 0
    bad: int = 0
    examples: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


SPEC_5XX = "/oembed"
"""The one route whose 5xx is the protocol's: oEmbed answers ``501 Not Implemented`` for a format
it does not serve (oembed.com, 2.3.5). The whole-API runs leave it out; :func:`schemathesis_run`
with ``only=SPEC_5XX`` checks it against its documented statuses instead, so a 500 still fails."""


def schemathesis_run(url: str, token: str | None, seed: int, max_examples: int, max_time: float,
                     out: Path, phases: str = "examples,coverage,fuzzing,stateful", only: str | None = None,
                     headers: list[str] | None = None, who: str = "", schema: Path | None = None) -> Fuzzed:
    """``schemathesis run`` on ``url``'s schema, checking ``not_a_server_error`` in ``phases``
    (every operation but :data:`SPEC_5XX`), or, with ``only``, that one path's answers keep to
    its documented status codes.

    Credentials: ``token`` (a Bearer token), or ``headers`` (``"Name: value"`` lines, e.g. a
    login cookie and this server's Origin) named ``who`` in the row; ``schema``: the OpenAPI
    document as a file (an anonymous caller may not read ``/openapi.json`` of a server with
    accounts). A run with a login cookie leaves ``/api/logout`` out: it would end its own login
    half-way and go on as the anonymous run."""
    cred = " (token on)" if token else (f" ({who})" if who else "")
    f = Fuzzed("schemathesis: " + (f"GET {only} (documented statuses)" if only else "whole API") + cred)
    tag = "-" + who.split()[0] if who else ""
    report = out / f"schemathesis-{phases.replace(',', '-')}{'-' + only.strip('/') if only else ''}{tag}.json"
    exe = Path(sys.executable).with_name("schemathesis")
    cmd = [str(exe), "run", *((str(schema), "--url", url) if schema else (f"{url}/openapi.json",)),
           "-n", str(max_examples), "--seed", str(seed),
           "-c", "status_code_conformance" if only else "not_a_server_error", "--phases", phases, "-w", "1",
           "--max-time", str(int(max_time)), "--report", "json", "--report-json-path", str(report),
           "--request-timeout", "30", "--generation-deterministic"]
    cookie = any(h.lower().startswith("cookie:") for h in headers or [])
    cmd += (["--include-path", only] if only else
            ["--exclude-path-regex", "^" + SPEC_5XX + "$" + ("|^/api/logout$" if cookie else "")])
    for h in ([f"Authorization: Bearer {token}"] if token else []) + list(headers or []):
        cmd += ["-H", h]
    # its own cache (.schemathesis/) goes beside the report, not into the working tree
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=max_time + 120, cwd=out)
    report.with_suffix(".log").write_text(r.stdout + r.stderr)
    try:
        d = json.loads(report.read_text())
    except (OSError, json.JSONDecodeError):
        f.bad, f.notes = 1, [f"no report: {r.stdout[-500:]} {r.stderr[-500:]}"]
        return f
    f.cases = int(d["test_cases"]["generated"])
    f.bad = int(d["test_cases"]["with_failures"]) + len(d.get("errors") or [])
    f.examples = [json.dumps(x)[:300] for x in (d.get("failures") or [])[:3]]
    links = re.findall(r"API Links:\s*(\d+) covered / (\d+) selected", r.stdout)
    if links:
        f.notes.append(f"stateful links covered: {links[0][0]} of {links[0][1]}")
    ops = d.get("operations", {})
    f.notes.append(f"{ops.get('tested', 0)} operations, stop: {d.get('stop_reason')}")
    return f


OPEN_WRITES = {("POST", "/api/login"), ("POST", "/api/logout"), ("POST", "/api/setup")}
"""The writes an anonymous caller may send: logging in, out, and the first-run form (refused
once an account exists)."""


def _fingerprint(data_dir: Path) -> dict[str, int]:
    """Row counts of every table and the files under the data dir: what a write would change."""
    with sqlite3.connect(data_dir / "heritage.db") as db:
        tables = [r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
        counts = {t: db.execute(f'SELECT COUNT(*) FROM "{t}"').fetchone()[0] for t in tables}
        counts["projects updated"] = hash(tuple(db.execute("SELECT * FROM projects ORDER BY id").fetchall()))
    counts["files"] = sum(1 for p in data_dir.rglob("*") if p.is_file() and "-journal" not in p.name
                          and not p.name.endswith(("-wal", "-shm")))
    return counts


def anonymous_writes(url: str, schema: dict, data_dir: Path, ids: dict[str, str]) -> Fuzzed:
    """Every route of ``schema`` that changes something, called with no credential on the
    project, job and other ids in ``ids`` (real ones, owned by an account; ``{path param:
    value}``, the rest a made-up id), with an empty and a plausible body. The rule: a 401 (no
    403, 404 or 2xx), and nothing in the data dir changed (:func:`_fingerprint` before and
    after)."""
    f = Fuzzed("anonymous calls to every route that changes something (accounts on)")
    before = _fingerprint(data_dir)
    routes = [(m.upper(), path) for path, ops in schema.get("paths", {}).items() for m in ops
              if m.upper() in ("POST", "PUT", "PATCH", "DELETE") and (m.upper(), path) not in OPEN_WRITES]
    import httpx

    with httpx.Client(base_url=url, timeout=60) as anon:
        # deletes last: were one let through, the routes after it would meet no project and prove nothing
        for method, path in sorted(routes, key=lambda r: (r[0] == "DELETE", r)):
            target = re.sub(r"\{(\w+)\}", lambda m: ids.get(m.group(1), "0123456789abcdef"), path)
            for body in ({}, {"title": "anonymous", "licence": "CC-BY-4.0", "kind": "train", "role": "owner"}):
                r = anon.request(method, target, json=body)
                f.cases += 1
                if r.status_code != 401:
                    f.bad += 1
                    f.examples.append(f"{method} {target}: {r.status_code} {r.text[:100]}")
    after = _fingerprint(data_dir)
    if after != before:
        f.bad += 1
        f.examples.append("the data dir changed: " + ", ".join(f"{k} {before.get(k)} -> {v}" for k, v in after.items()
                                                                if before.get(k) != v))
    f.notes.append(f"{len(routes)} routes, each with an empty and a plausible body, on real ids")
    return f


# ------------------------------------------------------------------------------ hypothesis
def _scene_zip(transforms: bytes | None = None, poses: bytes | None = None, n: int = 3) -> bytes:
    """A small posed scene (``n`` lego photos) with the given transforms.json / poses_bounds.npy."""
    frames = json.loads((LEGO / "transforms_train.json").read_text())["frames"][:n]
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for fr in frames:
            z.write(LEGO / (fr["file_path"][2:] + ".png"), "s/" + fr["file_path"][2:] + ".png")
        if transforms is not None:
            z.writestr("s/transforms.json", transforms)
        if poses is not None:
            z.writestr("s/poses_bounds.npy", poses)
    return buf.getvalue()


def _stored(data_dir: Path, pid: str) -> int:
    with sqlite3.connect(data_dir / "heritage.db") as db:
        return db.execute("SELECT COUNT(*) FROM uploads WHERE project_id = ?", (pid,)).fetchone()[0]


def _clean(text: str, data_dir: Path) -> bool:
    return "Traceback" not in text and str(data_dir) not in text and 'File "' not in text


def hypothesis_loaders(client, data_dir: Path, examples: int, seed: int = 0) -> list[Fuzzed]:
    """Each loader behind the API, fed generated input through the real app (``client``: an
    in-process ``TestClient``); returns one :class:`Fuzzed` per loader."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import seed as hseed
    from hypothesis import strategies as st

    pid = client.post("/api/projects", json={"title": "fuzz"}).json()["id"]
    out: list[Fuzzed] = []
    leaves = st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=8)
    json_values = st.recursive(leaves,
                               lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=8), kids,
                                                                                        max_size=4), max_leaves=20)
    base = json.loads((LEGO / "transforms_train.json").read_text())
    base["frames"] = base["frames"][:3]
    keys = ["camera_angle_x", "frames", "fl_x", "w", "h", "train_filenames", "test_filenames", "aabb_scale"]
    fkeys = ["file_path", "transform_matrix", "rotation"]

    @st.composite
    def transforms(draw):
        kind = draw(st.integers(0, 3))
        if kind == 0:
            return draw(st.binary(max_size=200))
        if kind == 1:
            return json.dumps(draw(json_values)).encode()
        d = json.loads(json.dumps(base))
        for _ in range(draw(st.integers(1, 4))):
            frames = d.get("frames")
            if draw(st.booleans()) and isinstance(frames, list) and frames:
                fr = frames[draw(st.integers(0, len(frames) - 1))]
                if isinstance(fr, dict):
                    fr[draw(st.sampled_from(fkeys))] = draw(json_values)
            else:
                d[draw(st.sampled_from(keys))] = draw(json_values)
        return json.dumps(d).encode()

    def check(f: Fuzzed, r, before: int, stored_ok: bool = True) -> None:
        f.cases += 1
        wrong = r.status_code >= 500 or not _clean(r.text, data_dir)
        if r.status_code >= 400 and _stored(data_dir, pid) != before:
            wrong = True
        if list((data_dir / "projects" / pid / "uploads").glob(".staging-*")):
            wrong = True
        if wrong:
            f.bad += 1
            if len(f.examples) < 3:
                f.examples.append(f"{r.status_code}: {r.text[:200]}")

    def upload(name: str, data: bytes, ctype: str = "application/zip"):
        return client.post(f"/api/projects/{pid}/uploads", files=[("files", (name, data, ctype))])

    cfg = settings(max_examples=examples, deadline=None, database=None, derandomize=True,
                   suppress_health_check=list(HealthCheck))

    f1 = Fuzzed("hypothesis: transforms.json in a scene zip")

    @cfg
    @given(transforms())
    def t_transforms(data):
        before = _stored(data_dir, pid)
        check(f1, upload("scene.zip", _scene_zip(transforms=data)), before)

    f2 = Fuzzed("hypothesis: poses_bounds.npy in a scene zip")

    @cfg
    @given(st.integers(0, 2), st.binary(max_size=300), st.lists(st.floats(allow_nan=True, width=32), max_size=60))
    def t_poses(kind, raw, vals):
        import numpy as np

        if kind == 0:
            data = raw
        else:
            buf = io.BytesIO()
            arr = np.array(vals, np.float32)
            np.save(buf, arr.reshape(3, -1) if kind == 2 and arr.size % 3 == 0 and arr.size else arr)
            data = buf.getvalue()
        before = _stored(data_dir, pid)
        check(f2, upload("llff.zip", _scene_zip(poses=data)), before)

    f3 = Fuzzed("hypothesis: camera-path JSON (render job)")

    @cfg
    @given(json_values, st.booleans())
    def t_path(value, wrap):
        body = {"kind": "render", "camera_path": {"keyframes": value} if wrap else (value if isinstance(value, dict)
                                                                                 else {"x": value})}
        r = client.post(f"/api/projects/{pid}/jobs", content=json.dumps(body),  # NaN / Infinity literals too
                        headers={"Content-Type": "application/json"})
        f3.cases += 1
        if r.status_code >= 500 or not _clean(r.text, data_dir):
            f3.bad += 1
            f3.examples.append(f"{r.status_code}: {r.text[:200]}") if len(f3.examples) < 3 else None

    f4 = Fuzzed("hypothesis: annotations JSON")

    @cfg
    @given(st.dictionaries(st.sampled_from(["text", "title", "position", "normal", "kind", "camera", "x"]),
                           json_values, max_size=5))
    def t_annotations(body):
        r = client.post(f"/api/projects/{pid}/annotations", content=json.dumps(body),
                        headers={"Content-Type": "application/json"})
        f4.cases += 1
        if r.status_code >= 500 or not _clean(r.text, data_dir):
            f4.bad += 1
            f4.examples.append(f"{r.status_code}: {r.text[:200]}") if len(f4.examples) < 3 else None

    f5 = Fuzzed("hypothesis: zip files (entries, names, links)")

    @cfg
    @given(st.lists(st.tuples(st.text(min_size=1, max_size=12), st.binary(max_size=64), st.integers(0, 3)),
                    min_size=0, max_size=4), st.binary(max_size=32))
    def t_zip(entries, tail):
        buf = io.BytesIO()
        try:
            with zipfile.ZipFile(buf, "w") as z:
                for name, data, mode in entries:
                    info = zipfile.ZipInfo(name)
                    info.external_attr = {0: 0o644, 1: 0o120777, 2: 0o40755, 3: 0o100755}[mode] << 16
                    z.writestr(info, data)
        except (ValueError, UnicodeEncodeError):
            return
        before = _stored(data_dir, pid)
        check(f5, upload("x.zip", buf.getvalue() + tail), before)

    f6 = Fuzzed("hypothesis: image files (headers, truncation, noise)")
    from PIL import Image

    img = io.BytesIO()
    Image.new("RGB", (40, 30), (120, 80, 40)).save(img, "PNG")
    jpg = io.BytesIO()
    Image.new("RGB", (40, 30), (120, 80, 40)).save(jpg, "JPEG")

    @cfg
    @given(st.sampled_from([img.getvalue(), jpg.getvalue()]), st.integers(0, 400), st.binary(max_size=24),
           st.integers(0, 2))
    def t_image(good, cut, noise, how):
        data = good[:cut] if how == 0 else good[:cut] + noise + good[cut + len(noise):] if how == 1 else noise + good
        before = _stored(data_dir, pid)
        check(f6, upload("photo.png", data, "image/png"), before)

    for f, t in ((f1, t_transforms), (f2, t_poses), (f3, t_path), (f4, t_annotations), (f5, t_zip), (f6, t_image)):
        try:
            hseed(seed)(t)()
        except Exception as e:  # noqa: BLE001  (hypothesis re-raises the first failing case: counted)
            f.bad = max(f.bad, 1)
            subs = getattr(e, "exceptions", [e])
            f.notes.append(f"{type(e).__name__}: " + "; ".join(f"{type(x).__name__}: {str(x)[:120]}" for x in subs))
        out.append(f)
    return out
