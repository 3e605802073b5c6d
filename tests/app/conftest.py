"""Fixtures of the web app tests: a real ``hnerf serve`` (tests/server/server_helpers.py), Debian's
Chromium through Python Playwright, pages at 1280 x 800, and the screenshot folder."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "server"))

from server_helpers import Server  # noqa: E402

from heritage_nerf.viewer.browser import unavailable  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
SHOTS = Path(os.environ.get("HNERF_APP_SCREENSHOTS", REPO / "tests" / "app" / "screenshots"))


def skip_without_browser():
    why = unavailable()
    if why is not None:
        pytest.skip(f"browser tests need Chromium + playwright: {why}")


@pytest.fixture(scope="session")
def shots() -> Path:
    """Where the tests save their 1280 x 800 screenshots (printed; $HNERF_APP_SCREENSHOTS overrides)."""
    SHOTS.mkdir(parents=True, exist_ok=True)
    print(f"\nweb app screenshots: {SHOTS}")
    return SHOTS


@pytest.fixture(scope="session")
def app_server(tmp_path_factory):
    """``hnerf serve`` with no worker: the pages, projects and uploads need none."""
    srv = Server(tmp_path_factory.mktemp("app") / "data", workers=0, extra=["--max-file-mb", "4"]).start()
    yield srv
    srv.stop()
