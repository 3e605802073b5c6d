"""What a client may see (server/scrub.py): no absolute server paths, no NaN."""

from __future__ import annotations

import json
import math

from heritage_nerf.server.scrub import clean, scrub_json, scrub_paths


def test_paths_are_cut_to_what_a_client_may_know(tmp_path):
    data = tmp_path / "heritage-data"
    text = (f"{data}/jobs/1f2e/scene: no training images; also /usr/lib/python3/site.py failed, "
            f"see C:\\Users\\me\\photos\\a.jpg and 'relative/path.png' at 12:30, ratio 3/4")
    out = scrub_paths(text, [data])
    assert str(tmp_path) not in out and "/usr/lib" not in out and "Users" not in out
    assert "jobs/1f2e/scene: no training images" in out and "site.py failed" in out and "a.jpg" in out
    assert "'relative/path.png'" in out and "12:30" in out and "3/4" in out
    assert scrub_paths("a plain sentence: fine.") == "a plain sentence: fine."
    advice = "create one with POST /api/projects, then GET /api/projects/{id}/jobs"
    assert scrub_paths(advice, [data]) == advice  # the API's routes are advice, not server paths


def test_events_and_reports_are_strict_json():
    ev = clean({"loss": float("nan"), "eta": float("inf"), "list": [1.0, -float("inf")], "n": 3, "ok": True})
    assert ev == {"loss": None, "eta": None, "list": [1.0, None], "n": 3, "ok": True}
    json.dumps(ev, allow_nan=False)
    import numpy as np

    assert clean(np.float32("nan")) is None and clean(np.float64(2.5)) == 2.5
    rep = scrub_json({"source_path": "/srv/data/jobs/x/work/images", "points": 3, "e": math.nan}, ["/srv/data"])
    assert rep == {"source_path": "jobs/x/work/images", "points": 3, "e": None}
