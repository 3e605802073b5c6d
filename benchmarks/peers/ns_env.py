"""The peers' own virtual environment (nerfstudio 1.1.5), created on first use.

Never a dependency of heritage-nerf: it lives in ``runs/peers/ns-venv`` (about 8 GB, a few
minutes; see ``../shared/docs/peers.md`` for why these exact versions). nerfacto builds
torchmetrics' LPIPS when the model is constructed, which downloads AlexNet weights; offline that
kills it before step 1, so the environment gets a ``TORCH_HOME`` of its own holding randomly
initialised AlexNet weights under the expected name. nerfstudio's own LPIPS is then meaningless:
every benchmark scores the peers' renders with heritage-nerf's metric code instead.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ROOT = Path(os.environ.get("HNERF_PEERS", REPO / "runs" / "peers"))
PINS = [["torch==2.14.1", "torchvision==0.29.1"], ["nerfstudio==1.1.5"]]
ALEXNET = "hub/checkpoints/alexnet-owt-7be5be79.pth"


class PeerUnavailable(RuntimeError):
    """The peers' environment cannot be made here; the message says why."""


def python(root: Path = ROOT) -> Path:
    """The environment's interpreter, installing the environment first if it is not complete."""
    venv = root / "ns-venv"
    py, stamp = venv / "bin" / "python", venv / ".hnerf-complete"
    if not stamp.exists():
        if os.environ.get("HNERF_PEERS_NO_INSTALL"):
            raise PeerUnavailable(f"the peers' environment {venv} is not installed (HNERF_PEERS_NO_INSTALL is set); "
                                  "run benchmarks/paper_tables.py without it once to create it")
        print(f"creating the peers' environment in {venv} (nerfstudio; several GB, minutes)", flush=True)
        steps = [[sys.executable, "-m", "venv", str(venv)],
                 [str(py), "-m", "pip", "install", "-q", "--upgrade", "pip"],
                 *[[str(py), "-m", "pip", "install", "-q", *pins] for pins in PINS]]
        for cmd in steps:
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                tail = (res.stderr or res.stdout).strip().splitlines()[-3:]
                raise PeerUnavailable(f"`{' '.join(cmd[-3:])}` failed: {' / '.join(tail)}")
        stamp.write_text(" ".join(p for pins in PINS for p in pins) + "\n")
    return py


def env(root: Path = ROOT) -> dict:
    """Process environment for the peers: an offline ``TORCH_HOME`` with the AlexNet stub."""
    home = root / "torch-home"
    weights = home / ALEXNET
    if not weights.exists():
        weights.parent.mkdir(parents=True, exist_ok=True)
        code = ("import torch, torchvision, sys; torch.manual_seed(0); "
                "torch.save(torchvision.models.alexnet().state_dict(), sys.argv[1])")
        subprocess.run([str(python(root)), "-c", code, str(weights)], check=True, capture_output=True)
    out = dict(os.environ)
    out.update({"TORCH_HOME": str(home), "PYTHONNOUSERSITE": "1", "PYTHONPATH": ""})
    return out
