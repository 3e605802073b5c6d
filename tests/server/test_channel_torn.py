"""A job's events file never keeps a torn line: a write the disk cuts short is taken back whole.

The short write is real: a child process lowers its file-size limit (``RLIMIT_FSIZE``) to a few
bytes past the file's end, so the kernel writes part of the line and refuses the rest, as a full
disk does. Before the fix the part stayed, the next event joined it into one line no JSON reader
parses, and the job's history broke at it for good (the reliability bench's full-disk case).
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

from heritage_nerf.server.channel import FileChannel

CHILD = textwrap.dedent("""
    import resource, signal, sys
    from heritage_nerf.server.channel import FileChannel
    ch = FileChannel(sys.argv[1])
    ch.publish("j1", {"type": "progress", "step": 1})
    path = ch._events("j1")
    size = path.stat().st_size
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a refused write is an error, not a killed process
    resource.setrlimit(resource.RLIMIT_FSIZE, (size + 20, resource.RLIM_INFINITY))
    try:
        ch.publish("j1", {"type": "progress", "step": 2, "note": "x" * 200})
        print("written")
    except OSError as e:
        print("refused", e.errno, path.stat().st_size == size)
    resource.setrlimit(resource.RLIMIT_FSIZE, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
    ch.publish("j1", {"type": "progress", "step": 3})
""")


def test_a_write_cut_short_leaves_no_torn_line(tmp_path):
    r = subprocess.run([sys.executable, "-c", CHILD, str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    out = r.stdout.split()
    assert out[0] == "refused" and out[2] == "True", r.stdout  # the error is raised, the file as before
    lines = (tmp_path / "jobs" / "j1" / "events.jsonl").read_text().splitlines()
    events = [json.loads(x) for x in lines]  # every line parses
    assert [e["step"] for e in events] == [1, 3] and [e["seq"] for e in events] == [1, 2]
    assert [e["step"] for e in FileChannel(tmp_path).history("j1")] == [1, 3]


def test_readers_skip_a_line_a_power_cut_tore(tmp_path):
    ch = FileChannel(tmp_path)
    ch.publish("j2", {"type": "progress", "step": 1})
    with open(ch._events("j2"), "ab") as f:
        f.write(b'{"type": "progress", "st\n[1, 2]\n')  # torn, and valid JSON that is no event
    ch.publish("j2", {"type": "state", "state": "done"})
    assert [e["type"] for e in ch.history("j2")] == ["progress", "state"]

    async def first_two():
        got = []
        async for ev, _ in ch.tail("j2", 0):
            got.append(ev["type"])
            if len(got) == 2:
                return got

    import asyncio
    from concurrent.futures import ThreadPoolExecutor

    # a loop of its own in a thread: an earlier test in the same process may leave one running here
    with ThreadPoolExecutor(1) as pool:
        got = pool.submit(lambda: asyncio.run(asyncio.wait_for(first_two(), 10))).result(30)
    assert got == ["progress", "state"]
