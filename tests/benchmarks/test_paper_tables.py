"""The paper-tables harness (benchmarks/paper_tables.py): its arithmetic, its tables, a tiny run."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benchmarks"))

import paper_report  # noqa: E402


def _row(region, system, psnr, t=180.0, **kw):
    return {"region": region, "system": system, "psnr": psnr, "ssim": 0.5, "lpips": 0.4, "train_s": t,
            "steps": 100, "minutes": 3.0, "curve": [(10.0, psnr - 4), (t, psnr)], **kw}


def test_tables_have_a_row_per_system_and_region_and_say_why_a_peer_did_not_run():
    rows = [_row("kitchen-a", "ours-depth", 20.0, depth_rmse_m=0.1234, continuous_psnr=19.0),
            _row("kitchen-b", "ours-depth", 22.0),
            _row("kitchen-a", "vanilla-nerf", 17.0),
            _row("kitchen-b", "vanilla-nerf", 17.5),
            {"region": "kitchen-a", "system": "nerfacto", "minutes": 3.0, "error": "PeerUnavailable: no venv"},
            {"region": "kitchen-a", "system": "ours-ttq", "target": 17.0, "reached_s": 30.2,
             "ladder": [(15.0, 12.0, 15.1), (30.0, 17.5, 30.2)]},
            {"region": "kitchen-b", "system": "ours-ttq", "target": 17.5, "reached_s": None,
             "ladder": [(15.0, 9.0, 15.0), (120.0, 16.0, 120.0)]}]
    md = paper_report.markdown(rows, "test machine", 3.0, 4)
    t1 = md.split("**Table 1**")[1].split("**Table 2**")[0]
    lines = [ln for ln in t1.splitlines() if ln.startswith("| ") and "method" not in ln]
    assert len(lines) == 3  # NeRF, nerfacto, ours-depth (systems without rows are left out)
    ours = next(ln for ln in lines if ln.startswith("| ours, sensor depth"))
    cells = [c.strip() for c in ours.strip("|").split("|")]
    assert cells[1] == "21.00" and cells[3] == "0.400" and cells[4] == "3.0 min" and cells[5] == "31.68 / 0.956 / 0.194"
    assert "not run: PeerUnavailable: no venv" in next(ln for ln in lines if ln.startswith("| nerfacto"))
    t2 = md.split("**Table 2**")[1].split("**Table 3**")[0]
    assert len([ln for ln in t2.splitlines() if ln.startswith("| kitchen-")]) == 5  # the ladder has no row
    assert "| 0.123 |" in t2
    t3 = md.split("**Table 3**")[1]
    a = next(ln for ln in t3.splitlines() if ln.startswith("| kitchen-a"))
    # NeRF: 17.00 in 180 s; the 30 s run of ours (30.2 s of training) is the first to reach it
    assert [c.strip() for c in a.strip("|").split("|")] == ["kitchen-a", "17.00", "180 s", "30 s", "17.50", "0.17",
                                                              "20.00 dB"]
    b = next(ln for ln in t3.splitlines() if ln.startswith("| kitchen-b"))
    assert "not within 120 s (15 s: 9.00, 120 s: 16.00)" in b


@pytest.mark.shared_data
def test_a_tiny_run_writes_every_table(shared_datasets, tmp_path, monkeypatch):
    """Two of ours for a few steps on one real region, and a peer whose environment is missing."""
    import paper_tables

    monkeypatch.setenv("HNERF_PEERS", str(tmp_path / "no-peers"))
    monkeypatch.setenv("HNERF_PEERS_NO_INSTALL", "1")
    results, store, fig = tmp_path / "results.md", tmp_path / "store.json", tmp_path / "fig.png"
    # a NeRF baseline row that a few steps of ours beat, so that the time-to-quality ladder stops at once
    store.write_text(json.dumps({"kitchen-a/vanilla-nerf": {"region": "kitchen-a", "system": "vanilla-nerf",
                                 "psnr": 3.0, "ssim": 0.0, "lpips": 1.0, "train_s": 180.0, "steps": 1,
                                 "minutes": 3.0, "curve": [[180.0, 3.0]]}}))
    rc = paper_tables.main(["--regions", "kitchen-a", "--systems", "ours-depth,ours-nodepth,nerfacto,ours-ttq",
                            "--preset", "tiny", "--steps", "12", "--work", str(tmp_path / "work"),
                            "--store", str(store), "--results", str(results), "--figure", str(fig)])
    assert rc == 0
    rows = json.loads(store.read_text())
    assert set(rows) == {"kitchen-a/vanilla-nerf", "kitchen-a/ours-depth", "kitchen-a/ours-nodepth",
                         "kitchen-a/nerfacto", "kitchen-a/ours-ttq"}
    ttq = rows["kitchen-a/ours-ttq"]
    assert ttq["target"] == 3.0 and len(ttq["ladder"]) == 1 and ttq["reached_s"] == ttq["ladder"][0][2]
    for key in ("kitchen-a/ours-depth", "kitchen-a/ours-nodepth"):
        r = rows[key]
        assert r["steps"] == 12 and r["views"] == 3 and math.isfinite(r["psnr"]) and r["depth_rmse_m"] > 0
        assert r["curve"] and r["curve"][-1][0] == pytest.approx(r["train_s"], abs=1e-3)
    assert len(rows["kitchen-a/ours-nodepth"]["curve"]) == 1  # snapshots only for the plot's system
    assert "not installed" in rows["kitchen-a/nerfacto"]["error"]
    md = results.read_text()
    for part in ("**Table 1**", "**Table 2**", "**Table 3**", "| ours, no depth |", "not run:"):
        assert part in md
    assert fig.stat().st_size > 1000
    # the held-out frames are the region's positions 2, 5 and 8, by name
    sensor = json.loads((tmp_path / "work" / "kitchen-a" / "sensor" / "transforms.json").read_text())
    assert sensor["test_filenames"] == [f"images/frame-0000{k}0.png" for k in (2, 5, 8)]
    assert len(sensor["train_filenames"]) == 7
