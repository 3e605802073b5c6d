"""Bad input over HTTP: each gets a 4xx that says what to do, and nothing partial is stored."""

from __future__ import annotations

import io
import json
import sqlite3
import zipfile

import numpy as np
import pytest
from PIL import Image
from server_helpers import Server, make_project


def _jpeg(seed: int = 0, size: int = 64) -> bytes:
    rng = np.random.default_rng(seed)
    buf = io.BytesIO()
    Image.fromarray(rng.integers(0, 255, (size, size, 3), dtype=np.uint8)).save(buf, "JPEG", quality=90)
    return buf.getvalue()


def _png_zeros(w: int, h: int) -> bytes:
    buf = io.BytesIO()
    Image.new("L", (w, h)).save(buf, "PNG")
    return buf.getvalue()


def _video(frames: int = 4) -> bytes:
    import av

    buf = io.BytesIO()
    with av.open(buf, "w", format="mp4") as c:
        s = c.add_stream("libx264", rate=5)
        s.width = s.height = 64
        s.pix_fmt = "yuv420p"
        for i in range(frames):
            f = av.VideoFrame.from_ndarray(np.full((64, 64, 3), 40 * i, np.uint8), format="rgb24")
            for p in s.encode(f):
                c.mux(p)
        for p in s.encode(None):
            c.mux(p)
    return buf.getvalue()


def _zip(entries: dict[str, bytes], link: str | None = None) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in entries.items():
            z.writestr(name, data)
        if link:
            info = zipfile.ZipInfo(link)
            info.external_attr = (0o120777 << 16)
            z.writestr(info, "/etc/passwd")
    return buf.getvalue()


def _stored(srv: Server, pid: str) -> tuple[list, int]:
    """Files under the project's upload folder, and its upload rows in the database."""
    d = srv.data_dir / "projects" / pid / "uploads"
    files = sorted(p.name for p in d.rglob("*")) if d.exists() else []
    with sqlite3.connect(srv.data_dir / "heritage.db") as c:
        rows = c.execute("SELECT COUNT(*) FROM uploads WHERE project_id = ?", (pid,)).fetchone()[0]
    return files, rows


CASES = {
    "empty file": ([("files", ("a.jpg", b"", "image/jpeg"))], 422, "empty"),
    "not an image": ([("files", ("notes.jpg", b"hello, not a photo" * 10, "image/jpeg"))], 422, "neither"),
    "truncated jpeg": ([("files", ("cut.jpg", _jpeg()[:600], "image/jpeg"))], 422, "damaged"),
    "undecodable video": ([("files", ("clip.mp4", _video()[:300], "video/mp4"))], 422, "neither"),
    "zip with ../x": ([("files", ("evil.zip", _zip({"../x.jpg": _jpeg()}), "application/zip"))], 422, "outside"),
    "absolute zip entry": ([("files", ("abs.zip", _zip({"/tmp/x.jpg": _jpeg()}), "application/zip"))], 422,
                           "outside"),
    "zip with a link": ([("files", ("link.zip", _zip({"a.jpg": _jpeg()}, link="b.jpg"), "application/zip"))], 422,
                        "link"),
    "zip bomb": ([("files", ("bomb.zip", _zip({"a.jpg": bytes(3 << 20)}), "application/zip"))], 413, "expands"),
    "too many pixels": ([("files", ("huge.png", _png_zeros(2000, 2000), "image/png"))], 413, "pixels"),
    "oversize file": ([("files", ("big.jpg", _jpeg() + bytes(5 << 20), "image/jpeg"))], 413, "limit"),
    "one bad among good": ([("files", ("a.jpg", _jpeg(1), "image/jpeg")), ("files", ("b.jpg", _jpeg(2), "image/jpeg")),
                            ("files", ("c.jpg", _jpeg(3)[:500], "image/jpeg"))], 422, "c.jpg"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_upload_is_refused_and_nothing_is_stored(platform, case):
    files, status, words = CASES[case]
    with platform.client() as c:
        pid = make_project(c, case)
        r = c.post(f"/api/projects/{pid}/uploads", files=files)
        assert r.status_code == status, r.text
        assert words in r.json()["detail"]
        assert _stored(platform, pid) == ([], 0)
        assert c.get(f"/api/projects/{pid}/uploads").json()["files"] == []


def test_no_files_unknown_project_and_a_job_with_nothing_uploaded(platform):
    with platform.client() as c:
        pid = make_project(c)
        r = c.post(f"/api/projects/{pid}/uploads", data={"x": "1"})
        assert r.status_code == 422 and "'files'" in r.json()["detail"]
        r = c.get("/api/projects/0123456789abcdef")
        assert r.status_code == 404 and "POST /api/projects" in r.json()["detail"]
        r = c.post("/api/projects/0123456789abcdef/uploads", files=[("files", ("a.jpg", _jpeg(), "image/jpeg"))])
        assert r.status_code == 404
        r = c.post(f"/api/projects/{pid}/jobs", json={"kind": "pipeline", "preset": "tiny"})
        assert r.status_code == 422 and "upload" in r.json()["detail"]
        r = c.post(f"/api/projects/{pid}/jobs", json={"kind": "bake"})
        assert r.status_code == 422 and "train" in r.json()["detail"]
        r = c.post(f"/api/projects/{pid}/jobs", json={"kind": "train", "preset": "huge"})
        assert r.status_code == 422 and "tiny" in r.json()["detail"]
        with sqlite3.connect(platform.data_dir / "heritage.db") as db:
            assert db.execute("SELECT COUNT(*) FROM jobs WHERE project_id = ?", (pid,)).fetchone()[0] == 0
        assert c.get("/api/jobs/0123456789abcdef").status_code == 404
        assert c.get(f"/api/projects/{pid}/asset/manifest.json").status_code == 404


BAD_SETTINGS = [
    ({"budget": 0}, "budget"), ({"budget": -1}, "budget"), ({"budget": 1e9}, "budget"), ({"budget": "ten"}, "budget"),
    ({"budget": "NaN"}, "budget"), ({"minutes": 0}, "minutes"), ({"downscale": 0}, "downscale"),
    ({"downscale": 2.5}, "downscale"), ({"max_size": 10}, "max_size"), ({"max_features": "many"}, "max_features"),
    ({"holdout": 1}, "holdout"), ({"holdout": -2}, "holdout"), ({"train_on_all": "maybe"}, "train_on_all"),
    ({"preset": "huge"}, "preset"), ({"video_size": 1e6}, "video_size"), ({"kind": "everything"}, "kind"),
]


def test_bad_job_settings_are_refused_with_a_message_and_nothing_is_queued(platform):
    with platform.client() as c:
        pid = make_project(c)
        one = [("files", ("a.jpg", _jpeg(1), "image/jpeg"))]
        assert c.post(f"/api/projects/{pid}/uploads", files=one).status_code == 200
        for settings, field in BAD_SETTINGS:
            r = c.post(f"/api/projects/{pid}/jobs", json={"kind": "pipeline", **settings})
            assert r.status_code == 422, (settings, r.text)
            detail = r.json()["detail"]
            assert isinstance(detail, str) and field in detail, (settings, detail)
        with sqlite3.connect(platform.data_dir / "heritage.db") as db:
            assert db.execute("SELECT COUNT(*) FROM jobs WHERE project_id = ?", (pid,)).fetchone()[0] == 0
        # the new endpoints: unknown ids are 404, wrong states 409, bad sizes 422
        for what in ("pause", "resume"):
            r = c.post(f"/api/jobs/0123456789abcdef/{what}")
            assert r.status_code == 404 and "GET /api/projects/{id}/jobs" in r.json()["detail"]
        r = c.get(f"/api/projects/{pid}/views")
        assert r.status_code == 404 and "process" in r.json()["detail"]
        assert c.get(f"/api/projects/{pid}/views/0/photo").status_code == 404
        assert c.get("/api/jobs/0123456789abcdef/evaluation/0").status_code == 404


def test_good_photos_video_and_zip_are_stored_under_ids(platform):
    with platform.client() as c:
        pid = make_project(c)
        r = c.post(f"/api/projects/{pid}/uploads", files=[("files", ("../../etc/a.jpg", _jpeg(1), "image/jpeg")),
                                                          ("files", ("clip.mp4", _video(), "video/mp4")),
                                                          ("files", ("p.zip", _zip({"x/1.jpg": _jpeg(2),
                                                                                    "x/2.jpg": _jpeg(3)}),
                                                                     "application/zip"))])
        assert r.status_code == 200, r.text
        kinds = sorted(f["kind"] for f in r.json()["files"])
        assert kinds == ["image", "image", "image", "video"]
        assert r.json()["files"][0]["name"] == "a.jpg"  # a label only
        files, rows = _stored(platform, pid)
        assert rows == 4 and len(files) == 4
        assert all(len(f.split(".")[0]) == 16 for f in files)  # named by ids, never by the client


def test_token_required_when_bound_beyond_loopback(tmp_path):
    srv = Server(tmp_path / "data", workers=0, host="0.0.0.0").start()  # generates a token and prints it
    try:
        import httpx

        assert srv.token
        r = httpx.get(f"{srv.url}/api/health")
        assert r.status_code == 401 and "Authorization: Bearer" in r.json()["detail"]
        r = httpx.post(f"{srv.url}/api/projects", json={"title": "x"}, headers={"Authorization": "Bearer wrong"})
        assert r.status_code == 401
        with srv.client() as c:
            assert c.get("/api/health").json()["ok"] is True
        from websockets.exceptions import InvalidStatus
        from websockets.sync.client import connect

        ws_url = srv.url.replace("http", "ws") + "/api/jobs/0123456789abcdef/events"
        with pytest.raises(InvalidStatus) as e:  # no token: the handshake is refused
            connect(ws_url, open_timeout=30)
        assert e.value.response.status_code == 403
        with connect(ws_url + f"?token={srv.token}", open_timeout=30) as ws:  # the WebSocket's ?token=
            assert "no job" in json.loads(ws.recv(timeout=10))["message"]
        # the login page sets a cookie that then carries the token
        with httpx.Client(base_url=srv.url) as c:
            assert c.post("/api/login", data={"token": srv.token}).status_code == 303
            assert c.get("/api/health").status_code == 200
        assert not (srv.data_dir / "projects").exists()
    finally:
        srv.stop()


def test_openapi_documents_the_contract(platform):
    with platform.client() as c:
        paths = c.get("/openapi.json").json()["paths"]
        assert c.get("/docs").status_code == 200
    for p in ("/api/health", "/api/projects", "/api/projects/{pid}", "/api/projects/{pid}/uploads",
              "/api/projects/{pid}/jobs", "/api/jobs/{jid}", "/api/jobs/{jid}/cancel",
              "/api/projects/{pid}/asset/{name}", "/api/projects/{pid}/export", "/api/projects/{pid}/annotations"):
        assert p in paths, p
