"""What a client may see: no absolute server paths in messages, no NaN in events.

Library errors name the files they failed on (``/srv/heritage-data/jobs/1f.../scene: ...``); a
client needs to know *what* failed, not where the server keeps its data, so every message that
leaves the server goes through :func:`scrub_paths`. Events are JSON for browsers, which cannot
parse ``NaN``: :func:`clean` turns every non-finite float into ``null``.
"""

from __future__ import annotations

import math
import numbers
import re
from pathlib import Path

# an absolute POSIX path (two components or more) or a Windows drive path; the API's own routes
# (``POST /api/projects``), which messages name as advice, are not server paths
_ABS = re.compile(r"(?<![\w.:/-])(?!/api/)(?:/(?:[^\s'\"/:,;()\[\]{}<>]+/)+|[A-Za-z]:\\(?:[^\s'\"\\:,;()]+\\)+)")


def scrub_paths(text: str, roots: list | None = None) -> str:
    """``text`` with every absolute path cut to what follows the data dir (``roots``) or, for any
    other absolute path, to its last component."""
    for r in roots or []:
        for form in {str(Path(r)), str(Path(r).resolve())}:
            if form and form != "/":
                text = text.replace(form.rstrip("/") + "/", "").replace(form, ".")
    return _ABS.sub("", text)


def clean(value):
    """``value`` with NaN / infinity replaced by None, in nested dicts, lists and tuples."""
    if isinstance(value, numbers.Real) and not isinstance(value, numbers.Integral):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean(v) for v in value]
    return value


def scrub_json(value, roots: list | None = None):
    """:func:`clean` and :func:`scrub_paths` over every string of a JSON value."""
    if isinstance(value, str):
        return scrub_paths(value, roots)
    if isinstance(value, dict):
        return {k: scrub_json(v, roots) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [scrub_json(v, roots) for v in value]
    return clean(value)
