"""Helpers of the web app tests (a module of its own: test files import it, never conftest)."""

from __future__ import annotations

VIEWPORT = {"width": 1280, "height": 800}
"""The size of every page and screenshot."""


def new_page(browser, url: str):
    page = browser.new_page(viewport=VIEWPORT, device_scale_factor=1, accept_downloads=True)
    page.errors = []  # type: ignore[attr-defined]
    page.on("pageerror", lambda e: page.errors.append(str(e)))
    page.goto(url)
    return page
