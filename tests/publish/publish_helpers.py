"""Data of the publishing tests (a module of its own: test files import it, never conftest)."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "samples" / "lego_100"

META = {"title": "Lego bulldozer", "object": "a toy bulldozer", "place": "Blender studio",
        "community": "NeRF researchers", "date": "2020", "creator": "heritage-nerf tests",
        "licence": "", "description": "A toy, baked for the publishing tests."}

STEP_CAMERAS = [
    {"position": [3.0, -3.0, 2.0], "look_at": [0.0, 0.0, 0.0], "fovY": 40},
    {"position": [-3.5, -1.0, 1.5], "look_at": [0.0, 0.0, 0.2], "fovY": 45},
    {"position": [0.5, 4.0, 2.5], "look_at": [0.0, 0.0, 0.0], "fovY": 35},
]


def a_tour() -> dict:
    return {"title": "Around the bulldozer", "lang": "en",
            "steps": [{"title": f"Step {i + 1}", "text": f"**Look** at part {i + 1}.", "camera": cam}
                      for i, cam in enumerate(STEP_CAMERAS)]}
