"""The live channel between a job's worker and the web process: events out, preview requests in.

Two transports with one interface, chosen with the queue:

- :class:`FileChannel` (SQLite queue, one machine or a shared data dir): the worker appends JSON
  lines to ``jobs/<id>/events.jsonl`` (one ``write`` per line, ``O_APPEND``) and writes preview
  frames as files next to it, atomically, before the line naming them; the web process tails the
  file. A preview request is one small file the web process writes atomically and the worker
  takes with a rename (so a request is taken once).
- :class:`RedisChannel` (``--queue redis://``): a Redis stream per job (history + blocking reads,
  frames inside the entries) and a key per job for the latest preview request. Works across
  machines without the latency of tailing files on a network filesystem.

Events are dicts with ``type`` plus fields; the channel adds ``seq`` (1, 2, ... per job) and
``time``. A frame travels with its ``preview`` event as PNG bytes. Events are strict JSON: a NaN or
infinity (a loss before the first step) is written as ``null``.
"""

from __future__ import annotations

import asyncio
import errno
import json
import os
import time
from pathlib import Path

from heritage_nerf.files import write_atomic
from heritage_nerf.server.scrub import clean

HISTORY = 200
"""Events sent to a client when it connects."""
KEEP_FRAMES = 8
"""Preview frames kept per job on disk (older ones are deleted)."""
STREAM_MAXLEN = 5000
TAIL_BYTES = 1 << 20
"""How much of the end of an events file history and tail read at first."""
STREAM_TTL = 7 * 24 * 3600


def job_dir(data_dir: Path, job_id: str) -> Path:
    return Path(data_dir) / "jobs" / job_id


def _event(line: bytes) -> dict | None:
    """One events-file line as its event; None for a blank line or one that is not an event (the
    writer never leaves a torn line, but a power cut in the middle of a write can)."""
    if not line.strip():
        return None
    try:
        ev = json.loads(line)
    except ValueError:
        return None
    return ev if isinstance(ev, dict) and isinstance(ev.get("seq"), int) else None


class FileChannel:
    """Events and preview requests through files in the job's folder."""

    def __init__(self, data_dir: str | Path):
        self.data_dir = Path(data_dir)
        self._seq: dict[str, int] = {}

    def _events(self, job_id: str) -> Path:
        return job_dir(self.data_dir, job_id) / "events.jsonl"

    # -------------------------------------------------- worker side
    def publish(self, job_id: str, event: dict, frame: bytes | None = None) -> dict:
        d = job_dir(self.data_dir, job_id)
        d.mkdir(parents=True, exist_ok=True)
        if job_id not in self._seq:  # a resumed job continues the numbering
            self._seq[job_id] = sum(1 for _ in open(self._events(job_id), "rb")) if self._events(job_id).exists() else 0
        self._seq[job_id] += 1
        seq = self._seq[job_id]
        event = {**event, "seq": seq, "time": time.time()}
        if frame is not None:
            name = f"frame-{seq:08d}.png"
            write_atomic(d / "frames" / name, frame)
            event["frame"] = name
            for old in sorted((d / "frames").glob("frame-*.png"))[:-KEEP_FRAMES]:
                old.unlink(missing_ok=True)
        line = (json.dumps(clean(event), allow_nan=False) + "\n").encode()
        fd = os.open(self._events(job_id), os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            start = os.fstat(fd).st_size
            try:
                if os.write(fd, line) != len(line):  # a full disk (or a file size limit) cut it short
                    raise OSError(errno.ENOSPC, "No space left on device: an event was cut short")
            except OSError:
                # the torn line would join the next event into one line no reader can parse: a job's
                # history would break at it for good (found by the reliability bench's full disk)
                os.ftruncate(fd, start)
                self._seq[job_id] -= 1
                raise
        finally:
            os.close(fd)
        return event

    def take_preview_request(self, job_id: str) -> dict | None:
        path = job_dir(self.data_dir, job_id) / "preview-request.json"
        taken = path.with_suffix(".taken")
        try:
            os.replace(path, taken)
        except FileNotFoundError:
            return None
        try:
            return json.loads(taken.read_text())
        except (OSError, ValueError):
            return None

    # -------------------------------------------------- web side
    def request_preview(self, job_id: str, request: dict) -> None:
        write_atomic(job_dir(self.data_dir, job_id) / "preview-request.json", json.dumps(request).encode())

    def frame(self, job_id: str, event: dict) -> bytes | None:
        try:
            return (job_dir(self.data_dir, job_id) / "frames" / event["frame"]).read_bytes()
        except (KeyError, OSError):
            return None  # an old frame already replaced by newer ones

    def _tail_bytes(self, job_id: str, n: int) -> tuple[bytes, int]:
        """The last ``n`` bytes of the events file, from a line start, and the file size."""
        try:
            with open(self._events(job_id), "rb") as f:
                size = f.seek(0, os.SEEK_END)
                f.seek(max(0, size - n))
                data = f.read(size - max(0, size - n))
        except FileNotFoundError:
            return b"", 0
        if size > n:  # drop the partial first line
            data = data.split(b"\n", 1)[1] if b"\n" in data else b""
        return data, size

    def history(self, job_id: str, n: int = HISTORY) -> list[dict]:
        # a long training run writes megabytes of events: read only the end of the file
        data, _ = self._tail_bytes(job_id, TAIL_BYTES)
        events = [e for e in map(_event, data.splitlines()) if e is not None]
        return events[-n:]

    async def tail(self, job_id: str, after: int):
        """Yield ``(event, frame or None)`` for events with ``seq > after``, forever (poll 0.1 s)."""
        path = self._events(job_id)
        # start near the end: the events after ``after`` were written moments ago
        data, offset = self._tail_bytes(job_id, TAIL_BYTES)
        buf = data + b"\n" if data else b""
        for line in buf.split(b"\n"):
            if (ev := _event(line)) is not None and ev["seq"] > after:
                yield ev, (self.frame(job_id, ev) if "frame" in ev else None)
        buf = b""
        while True:
            try:
                with open(path, "rb") as f:
                    f.seek(offset)
                    chunk = f.read()
            except FileNotFoundError:
                chunk = b""
            if chunk:
                offset += len(chunk)
                buf += chunk
                *lines, buf = buf.split(b"\n")
                for line in lines:
                    if (ev := _event(line)) is not None and ev["seq"] > after:
                        yield ev, (self.frame(job_id, ev) if "frame" in ev else None)
            else:
                await asyncio.sleep(0.1)

    def close(self) -> None:
        pass


class RedisChannel:
    """Events in a Redis stream per job; preview requests in a key per job."""

    def __init__(self, url: str):
        import redis

        self.url = url
        self.r = redis.Redis.from_url(url)
        self._async = None

    def _key(self, job_id: str, what: str) -> str:
        return f"hnerf:job:{job_id}:{what}"

    def publish(self, job_id: str, event: dict, frame: bytes | None = None) -> dict:
        seq = int(self.r.incr(self._key(job_id, "seq")))
        event = {**event, "seq": seq, "time": time.time()}
        fields = {"e": json.dumps(clean(event), allow_nan=False)}
        if frame is not None:
            fields["f"] = frame
        key = self._key(job_id, "events")
        self.r.xadd(key, fields, maxlen=STREAM_MAXLEN, approximate=True)
        self.r.expire(key, STREAM_TTL)
        self.r.expire(self._key(job_id, "seq"), STREAM_TTL)
        return event

    def take_preview_request(self, job_id: str) -> dict | None:
        raw = self.r.getdel(self._key(job_id, "preview"))
        return json.loads(raw) if raw else None

    def request_preview(self, job_id: str, request: dict) -> None:
        self.r.set(self._key(job_id, "preview"), json.dumps(request), ex=3600)

    def history(self, job_id: str, n: int = HISTORY) -> list[dict]:
        entries = self.r.xrevrange(self._key(job_id, "events"), count=n)
        return [json.loads(fields[b"e"]) for _, fields in reversed(entries)]

    async def tail(self, job_id: str, after: int):
        import redis.asyncio as aredis

        r = aredis.Redis.from_url(self.url)
        last = "0-0"
        try:
            while True:
                res = await r.xread({self._key(job_id, "events"): last}, block=1000, count=100)
                for _, entries in res or []:
                    for entry_id, fields in entries:
                        last = entry_id
                        ev = json.loads(fields[b"e"])
                        if ev["seq"] > after:
                            yield ev, fields.get(b"f")
        finally:
            await r.aclose()

    def close(self) -> None:
        self.r.close()


def make_channel(cfg) -> FileChannel | RedisChannel:
    """The channel that goes with the queue of ``cfg`` (a :class:`ServerConfig`)."""
    return RedisChannel(cfg.queue) if cfg.queue_kind == "redis" else FileChannel(cfg.data_dir)
