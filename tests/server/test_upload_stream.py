"""Uploads are checked against the per-file limit while they stream (server/upload_stream.py): a
file past the limit stops being written at the limit and is deleted, whatever follows it."""

from __future__ import annotations

import pytest

from heritage_nerf.server.upload_stream import StreamedFiles
from heritage_nerf.server.uploads import UploadError

BOUNDARY = "xXxBoundaryxXx"
CTYPE = f"multipart/form-data; boundary={BOUNDARY}"


def body(parts: list[tuple[str, str | None, bytes]]) -> bytes:
    out = b""
    for name, filename, data in parts:
        disp = f'form-data; name="{name}"' + (f'; filename="{filename}"' if filename is not None else "")
        out += f"--{BOUNDARY}\r\nContent-Disposition: {disp}\r\nContent-Type: application/octet-stream\r\n\r\n".encode()
        out += data + b"\r\n"
    return out + f"--{BOUNDARY}--\r\n".encode()


def feed(stream: StreamedFiles, data: bytes, chunk: int, folder) -> int:
    """Feed ``data`` in chunks; returns the most bytes any file in ``folder`` ever held."""
    most = 0
    for i in range(0, len(data), chunk):
        stream.write(data[i:i + chunk])
        most = max([most, *(p.stat().st_size for p in folder.iterdir())])
    return most


def test_files_are_written_as_they_arrive(tmp_path):
    s = StreamedFiles(CTYPE, tmp_path, max_file_bytes=1000, max_files=10)
    data = body([("files", "a.jpg", b"A" * 700), ("other", None, b"ignored"), ("files", "../../b.png", b"B" * 10)])
    feed(s, data, 64, tmp_path)
    files = s.finish()
    assert [(label, n) for _, label, n in files] == [("a.jpg", 700), ("b.png", 10)]  # labels, never paths
    assert files[0][0].read_bytes() == b"A" * 700 and files[0][0].parent == tmp_path


def test_a_file_past_the_limit_is_cut_off_and_deleted_while_streaming(tmp_path):
    s = StreamedFiles(CTYPE, tmp_path, max_file_bytes=1000, max_files=10)
    data = body([("files", "big.jpg", b"X" * 50_000), ("files", "after.jpg", b"Y" * 100)])
    most = feed(s, data, 256, tmp_path)
    assert most <= 1000  # never more than the limit on disk
    with pytest.raises(UploadError) as e:
        s.finish()
    assert e.value.status == 413 and "big.jpg" in e.value.message and "limit" in e.value.message
    assert list(tmp_path.iterdir()) == []  # the cut file is gone; nothing after the refusal was kept


def test_too_many_files_no_files_and_not_multipart(tmp_path):
    s = StreamedFiles(CTYPE, tmp_path, max_file_bytes=1000, max_files=2)
    feed(s, body([("files", f"{i}.jpg", b"z") for i in range(3)]), 50, tmp_path)
    with pytest.raises(UploadError, match="more than 2 files"):
        s.finish()
    (tmp_path / "x").mkdir()
    s = StreamedFiles(CTYPE, tmp_path / "x", 1000, 2)
    s.write(body([("note", None, b"hello")]))
    with pytest.raises(UploadError, match="'files'"):
        s.finish()
    with pytest.raises(UploadError, match="multipart"):
        StreamedFiles("application/json", tmp_path, 1000, 2)
