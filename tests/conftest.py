"""Shared test fixtures."""

from __future__ import annotations

import os
import signal
from pathlib import Path

# A test run started in the background (``nohup make test &``) inherits SIGINT ignored, and an
# ignored signal stays ignored across exec: every server or training a test starts and stops with
# Ctrl-C would then never stop. A handler (unlike SIG_IGN) is reset to the default at exec.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# Before anything imports torch (see heritage_nerf/__init__.py: spinning OpenMP waits are
# catastrophic on a shared machine).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import pytest

REPO = Path(__file__).resolve().parents[1]


def shared_root() -> Path:
    """``$HNERF_SHARED`` or the repository's sibling ``../shared``."""
    return Path(os.environ.get("HNERF_SHARED", REPO.parent / "shared"))


@pytest.fixture(scope="session")
def shared_datasets() -> Path:
    """``<shared>/datasets`` (the real third-party test data), or skip the test when it is absent."""
    d = shared_root() / "datasets"
    if not d.is_dir():
        pytest.skip(f"shared datasets not found at {d} (set HNERF_SHARED to the folder holding datasets/)")
    return d


#: Test folders of small tensors, where torch's intra-op threads only add contention on a busy
#: machine (the end-to-end and capture tests keep every thread).
ONE_THREAD_DIRS = {"bake", "functional", "models", "render", "training"}


@pytest.fixture(autouse=True)
def one_torch_thread(request):
    """One torch thread for the tests in :data:`ONE_THREAD_DIRS`."""
    if request.path.parent.name not in ONE_THREAD_DIRS:
        yield
        return
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def export_asset(tmp_path_factory) -> Path:
    """One small baked asset per session: the ``tiny`` preset trained for a few seconds on the
    bundled lego sample at 50 x 50 px, baked with 5 x 5 texel patches so the files stay small
    (the export and measuring tests)."""
    import torch

    from heritage_nerf.bake import bake_run
    from heritage_nerf.training import train

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        root = tmp_path_factory.mktemp("export")
        train(REPO / "samples" / "lego_100", root / "run", preset="tiny", steps=150, downscale=2, device="cpu",
              sink=None, overrides={"max_rays": 1024, "hits_per_step": 8192})
        bake_run(root / "run", root / "asset", patch=5, extra_views=16, device="cpu")
    finally:
        torch.set_num_threads(before)
    return root / "asset"


@pytest.fixture(scope="session")
def browser():
    """One headless Chromium (software WebGL) for the whole session: Playwright's sync API allows
    one instance per thread, so every browser test (app, viewer, export, publish) shares this
    one. Skips when Chromium or playwright is missing, saying why."""
    from heritage_nerf.viewer.browser import launch, unavailable

    why = unavailable()
    if why is not None:
        pytest.skip(f"browser tests need Chromium + playwright: {why}")
    from playwright.sync_api import sync_playwright

    pw = sync_playwright().start()
    b = launch(pw)
    yield b
    b.close()
    pw.stop()
