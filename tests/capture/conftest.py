"""Fixtures of the capture tests: shared datasets (skipped when absent) and small synthetic inputs."""

from __future__ import annotations

import os
import zlib  # noqa: F401  (before anything imports pycolmap; see heritage_nerf.capture.sfm)
from pathlib import Path

import pytest

_REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def datasets(request) -> Path:
    """``<shared>/datasets``: the repository-wide ``shared_datasets`` fixture when it exists, else
    ``$HNERF_SHARED/datasets`` (default ``<repo>/../shared``); skips when absent."""
    try:
        return request.getfixturevalue("shared_datasets")
    except pytest.FixtureLookupError:
        d = Path(os.environ.get("HNERF_SHARED", _REPO.parent / "shared")) / "datasets"
        if not d.is_dir():
            pytest.skip(f"shared datasets not found at {d} (set HNERF_SHARED to the folder holding datasets/)")
        return d


@pytest.fixture(scope="session")
def fox_video(datasets, tmp_path_factory) -> Path:
    """A short H.264 MP4 (5 fps, width 540) made with PyAV from the first 16 fox JPEGs."""
    from heritage_nerf.capture.frames import encode_video

    from capture_helpers import need

    images = sorted(need(datasets / "instant_ngp_fox" / "fox" / "images").glob("*.jpg"))[:16]
    return encode_video(images, tmp_path_factory.mktemp("fox") / "fox.mp4", fps=5, width=540)
