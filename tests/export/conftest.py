"""Fixtures of the export tests: sample metadata and annotations (the small baked asset,
``export_asset``, is tests/conftest.py's, shared with the measuring tests)."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "samples" / "lego_100"


@pytest.fixture(scope="session")
def metadata() -> dict:
    return {"title": "Lego bulldozer <test>", "description": "A toy, baked for the export tests.",
            "creator": "heritage-nerf tests", "licence": "CC-BY-4.0", "year": 2026,
            "keywords": ["toy", "synthetic"]}


@pytest.fixture(scope="session")
def annotations() -> list[dict]:
    return [{"title": "Bucket", "text": "The front bucket & its teeth.", "anchor": [0.0, -0.6, 0.1]},
            {"title": "Cab", "text": "Where the driver sits.", "anchor": [0.0, 0.1, 0.4],
             "camera": {"position": [3.0, -3.0, 2.0], "look_at": [0.0, 0.0, 0.0], "fovY": 40}}]
