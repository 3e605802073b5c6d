"""A multipart upload read straight from the request stream into the staging folder.

Starlette's form parser spools every file to a temporary file first (in memory, then on disk past
1 MB) and only then hands it over, so a file over ``--max-file-mb`` was written in full before it
could be refused. Here each part of the ``files`` field goes chunk by chunk into its own file in
the upload's staging folder, and the per-file limit is checked on every chunk: past it the file is
deleted and nothing more of it is written. The rest of the body is still read (and discarded) so
the client gets the 413 answer instead of a broken connection; the request as a whole is bounded
by its ``Content-Length`` (server/auth.py) before any of this starts.
"""

from __future__ import annotations

from pathlib import Path

from python_multipart.multipart import MultipartParser, parse_options_header

from heritage_nerf.server.storage import new_id
from heritage_nerf.server.uploads import UploadError, _label

FIELD = "files"


class StreamedFiles:
    """Parts of field ``files`` written to ``folder`` as they arrive; ``files`` lists
    ``(path, label, bytes)``. ``error`` holds the first refusal (the stream is then only drained)."""

    def __init__(self, content_type: str, folder: Path, max_file_bytes: int, max_files: int):
        kind, opts = parse_options_header(content_type)
        if kind != b"multipart/form-data" or b"boundary" not in opts:
            raise UploadError(422, "send the files as multipart/form-data, in the field 'files'")
        self.folder, self.max_bytes, self.max_files = folder, max_file_bytes, max_files
        self.files: list[tuple[Path, str, int]] = []
        self.error: UploadError | None = None
        self._headers: dict[bytes, bytes] = {}
        self._field = b""
        self._out = None
        self._path: Path | None = None
        self._label = ""
        self._n = 0
        self._hname = b""
        self.parser = MultipartParser(opts[b"boundary"], {
            "on_part_begin": self._begin, "on_header_field": self._hfield, "on_header_value": self._hvalue,
            "on_headers_finished": self._headers_done, "on_part_data": self._data, "on_part_end": self._end})

    # -------------------------------------------------- parser callbacks
    def _begin(self) -> None:
        self._headers, self._hname, self._out, self._n = {}, b"", None, 0

    def _hfield(self, data: bytes, start: int, end: int) -> None:
        self._hname += data[start:end]

    def _hvalue(self, data: bytes, start: int, end: int) -> None:
        key = self._hname.lower()
        self._headers[key] = self._headers.get(key, b"") + data[start:end]

    def _headers_done(self) -> None:
        self._hname = b""
        _, opts = parse_options_header(self._headers.get(b"content-disposition", b""))
        name, filename = opts.get(b"name", b""), opts.get(b"filename")
        if name != FIELD.encode() or filename is None or self.error is not None:
            return  # another field, or draining after a refusal: not kept
        if len(self.files) >= self.max_files:
            self.error = UploadError(413, f"more than {self.max_files} files in one upload: send them in batches")
            return
        self._label = _label(filename.decode("utf-8", "replace"))
        self._path = self.folder / f"in-{len(self.files)}-{new_id()}"
        self._out = open(self._path, "wb")

    def _data(self, data: bytes, start: int, end: int) -> None:
        if self._out is None:
            return
        self._n += end - start
        if self._n > self.max_bytes:
            self._out.close()
            self._path.unlink(missing_ok=True)
            self._out = None
            self.error = UploadError(413, f"{self._label} is larger than the limit of {self.max_bytes} bytes: "
                                          "send a smaller file (or raise --max-file-mb)")
            return
        self._out.write(data[start:end])

    def _end(self) -> None:
        if self._out is not None:
            self._out.close()
            self._out = None
            self.files.append((self._path, self._label, self._n))

    # -------------------------------------------------- use
    def write(self, chunk: bytes) -> None:
        """Feed the next chunk of the request body."""
        self.parser.write(chunk)

    def finish(self) -> list[tuple[Path, str, int]]:
        """End of the body: the files, or the refusal (:class:`UploadError`)."""
        self.parser.finalize()
        if self._out is not None:  # a body cut off inside a part
            self._out.close()
            self._out = None
            self.error = self.error or UploadError(422, f"{self._label} was cut off: send it again")
        if self.error is not None:
            raise self.error
        if not self.files:
            raise UploadError(422, "no files in the upload: send them in the multipart field 'files'")
        return self.files

    def close(self) -> None:
        """Close the file being written (its buffered rest may not fit a full disk: the staging
        folder, and the file with it, is removed by the caller)."""
        out, self._out = self._out, None
        if out is not None:
            try:
                out.close()
            except OSError:
                pass
