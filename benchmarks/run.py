"""``make bench``: every benchmark, each writing its section of ``benchmarks/results.md``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

STEPS = [
    [sys.executable, str(HERE / "train_bench.py"), "--minutes", "2,5,10", "--size", "100"],
    [sys.executable, str(HERE / "bake_bench.py"), "--minutes", "5"],  # keeps runs/bench-asset
    [sys.executable, str(HERE / "viewer_bench.py"), "--asset", str(HERE.parent / "runs" / "bench-asset")],
    [sys.executable, str(HERE / "capture_bench.py")],
    [sys.executable, str(HERE / "server_bench.py")],
    # load held, faults survived, bad inputs tried (about 30 minutes; --short is the CI mode)
    [sys.executable, str(HERE / "reliability_bench.py")],
    # the method's own 10-view RGB-D protocol against NeRF and nerfacto (creates the peers' venv)
    [sys.executable, str(HERE / "paper_tables.py")],
    # metric lengths (kitchen, a capture of known geometry) and the evidence map against held-out error
    [sys.executable, str(HERE / "measure_bench.py"), "--make"],
]

if __name__ == "__main__":
    for cmd in STEPS:
        print("+", " ".join(cmd), flush=True)
        rc = subprocess.call(cmd)
        if rc != 0:
            sys.exit(rc)
