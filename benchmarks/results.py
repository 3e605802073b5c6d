"""``benchmarks/results.md`` is assembled from named sections, each owned by one benchmark script.

A section sits between ``<!-- begin NAME -->`` and ``<!-- end NAME -->``; rerunning a script
replaces only its own section, so the tables of the other benchmarks stay.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

RESULTS = Path(__file__).with_name("results.md")
HEADER = "# Benchmark results\n\nWritten by the scripts in `benchmarks/` (`make bench` runs them all).\n"


def update_section(name: str, markdown: str, title: str | None = None, path: Path = RESULTS) -> None:
    text = path.read_text() if path.exists() else HEADER
    stamp = time.strftime("%Y-%m-%d")
    body = f"<!-- begin {name} -->\n## {title or name}\n\n_{stamp}_\n\n{markdown.strip()}\n<!-- end {name} -->"
    pattern = re.compile(rf"<!-- begin {re.escape(name)} -->.*?<!-- end {re.escape(name)} -->", re.S)
    text = pattern.sub(lambda _: body, text) if pattern.search(text) else text.rstrip() + "\n\n" + body + "\n"
    path.write_text(text)
