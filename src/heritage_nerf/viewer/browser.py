"""Headless Chromium for the browser tests and the viewer benchmark (Python Playwright driving the
system's Chromium with software WebGL; ``playwright install`` is never needed).

:func:`unavailable` says why no browser can run here (or None); :func:`launch` starts one.
"""

from __future__ import annotations

import os
import shutil

#: The system Chromium (Debian's ``chromium`` package); ``$HNERF_CHROMIUM`` overrides it.
CHROMIUM = os.environ.get("HNERF_CHROMIUM", "/usr/bin/chromium")

#: Software WebGL (SwiftShader through ANGLE), no sandbox (root in CI), nothing fetched at start.
CHROMIUM_ARGS = [
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox",
    "--disable-background-networking", "--disable-component-update", "--no-first-run", "--disable-sync",
]


def unavailable() -> str | None:
    """Why the browser cannot run here (missing Chromium or Playwright), or None when it can."""
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)) and not shutil.which(CHROMIUM):
        return f"no Chromium at {CHROMIUM} (apt-get install chromium; scripts/ci_browser_deps.sh)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright Python package is not installed (pip install playwright; scripts/ci_browser_deps.sh)"
    return None


def launch(playwright, headless: bool = True, extra_args: list[str] | None = None):
    """A Chromium browser from a ``sync_playwright()`` context."""
    return playwright.chromium.launch(executable_path=CHROMIUM, headless=headless,
                                      args=CHROMIUM_ARGS + list(extra_args or []))
