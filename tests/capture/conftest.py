"""Fixtures of the capture tests: shared datasets (skipped when absent) and small synthetic inputs."""

from __future__ import annotations

import contextlib
import io
import os
import shutil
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


@pytest.fixture(scope="session")
def statue_scene(datasets, tmp_path_factory) -> tuple[Path, str]:
    """``(scene dir, printed report)``: the 9 statue photos plus a truncated JPEG and a text file
    through ``hnerf process`` at 640 px (about 15 s, run once for the tests that read it)."""
    from heritage_nerf.cli.main import main

    from capture_helpers import need

    src = tmp_path_factory.mktemp("statue_src") / "photos"
    shutil.copytree(need(datasets / "vggsfm_examples" / "statue" / "images"), src)
    first = sorted(src.glob("*.jpg"))[0].read_bytes()
    (src / "zz_truncated.jpg").write_bytes(first[: len(first) // 3])
    (src / "notes.txt").write_text("taken on a sunny day")
    out = tmp_path_factory.mktemp("statue") / "statue"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        rc = main(["process", "--images", str(src), "--out", str(out), "--max-size", "640",
                   "--max-features", "4096", "--quiet"])
    assert rc == 0, printed.getvalue()
    return out, printed.getvalue()
