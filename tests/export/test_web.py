"""The web bundle: its files, the checks on annotations, the zip, the CLI, and the unzipped bundle
served by ``python -m http.server`` (no server of ours) in Chromium: the model is drawn, the
metadata and the annotations are shown, the hotspot markers sit over the model and an annotation's
camera is applied on click.

The browser test is skipped when /usr/bin/chromium or playwright is missing
(scripts/ci_browser_deps.sh installs them).
"""

from __future__ import annotations

import io
import json
import socket
import subprocess
import sys
import time
import urllib.request
import zipfile

import numpy as np
import pytest

from heritage_nerf.export import ExportError
from heritage_nerf.export.web import check_annotations, web_bundle_files, web_bundle_zip
from heritage_nerf.viewer.browser import unavailable


def test_bundle_holds_viewer_asset_metadata_and_annotations(export_asset, metadata, annotations):
    files = web_bundle_files(export_asset, metadata, annotations)
    man = json.loads(files["asset/manifest.json"])
    pages = [p[k] for p in man["pages"] for k in ("mesh", "feat0", "feat1")] + man["evidence"]["pages"]
    assert {f"asset/{n}" for n in ["manifest.json", "mlp.json", *pages]} <= set(files)  # the evidence map too
    for name in pages + ["mlp.json"]:
        assert files[f"asset/{name}"] == (export_asset / name).read_bytes()
    assert {"index.html", "viewer/index.html", "viewer/app/viewer.js", "metadata.json",
            "annotations.json", "README.txt"} <= set(files)
    assert json.loads(files["metadata.json"]) == metadata
    notes = json.loads(files["annotations.json"])
    assert [n["title"] for n in notes] == ["Bucket", "Cab"]
    # position + look_at became the viewer's column-major c2w, the camera at its position
    assert notes[1]["camera"]["c2w"][12:15] == [3.0, -3.0, 2.0] and notes[1]["camera"]["fovY"] == 40
    page = files["index.html"].decode()
    assert "Lego bulldozer &lt;test&gt;" in page and "<test>" not in page  # escaped
    assert "The front bucket &amp; its teeth." in page and "CC-BY-4.0" in page
    assert "viewer/index.html?ui=0&amp;asset=../asset/" in page


def test_zip_is_the_files_and_deterministic(export_asset, metadata, annotations):
    files = web_bundle_files(export_asset, metadata, annotations)
    blob = web_bundle_zip(export_asset, metadata, annotations)
    assert blob == web_bundle_zip(export_asset, metadata, annotations)
    with zipfile.ZipFile(io.BytesIO(blob)) as z:
        assert sorted(z.namelist()) == sorted(files)
        assert all(z.read(n) == files[n] for n in files)


@pytest.mark.parametrize("bad, message", [
    ([{"title": "x", "text": "y"}], "anchor"),
    ([{"title": "x", "text": "y", "anchor": [0, 0, float("nan")]}], "finite"),
    ([{"title": 3, "text": "y", "anchor": [0, 0, 0]}], "title"),
    ([{"title": "x", "text": "y", "anchor": [0, 0, 0], "camera": {"c2w": [0] * 15}}], "c2w"),
    ([{"title": "x", "text": "y", "anchor": [0, 0, 0], "camera": {"position": [1, 0, 0]}}], "look_at"),
    ({"title": "x"}, "list"),
])
def test_bad_annotations_are_refused_with_the_reason(bad, message):
    with pytest.raises(ExportError, match=message):
        check_annotations(bad)


def test_not_an_asset_is_refused(tmp_path, metadata):
    with pytest.raises(ExportError, match="hnerf bake"):
        web_bundle_files(tmp_path, metadata, [])
    with pytest.raises(ExportError, match="metadata"):
        web_bundle_files(tmp_path, ["not", "a", "dict"], [])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def static_site(export_asset, metadata, annotations, tmp_path_factory):
    """The zipped bundle, unzipped and served by ``python -m http.server`` (nothing of ours)."""
    root = tmp_path_factory.mktemp("site")
    blob = web_bundle_zip(export_asset, metadata, annotations)
    zipfile.ZipFile(io.BytesIO(blob)).extractall(root)
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "http.server", str(port), "--bind", "127.0.0.1"],
                            cwd=root, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}/"
    try:
        for _ in range(100):
            try:
                urllib.request.urlopen(url, timeout=1).close()
                break
            except OSError:
                time.sleep(0.1)
        yield url
    finally:
        proc.terminate()
        proc.wait(10)


_WHY = unavailable()


@pytest.mark.skipif(_WHY is not None, reason=f"browser tests need Chromium + playwright: {_WHY}")
def test_static_bundle_shows_model_metadata_and_annotations(static_site, browser):
    from PIL import Image

    frame_api = "document.getElementById('hn-viewer').contentWindow.heritageViewer"
    # a page of the session browser (tests/conftest.py)
    page = browser.new_page(viewport={"width": 560, "height": 300}, device_scale_factor=1)
    try:
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(static_site)
        page.wait_for_function(f"() => {frame_api}", timeout=30_000)
        page.evaluate(f"() => {frame_api}.ready")
        assert page.evaluate(f"() => {frame_api}.error") is None
        page.wait_for_function("() => !document.querySelector('.hn-marker').hidden", timeout=10_000)
        png = page.frame_locator("#hn-viewer").locator("canvas").screenshot()
        rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
        off_bg = (np.abs(rgb - 255).max(-1) > 40).mean()  # the lego's background is white
        at_bg = (np.abs(rgb - 255).max(-1) <= 3).mean()
        assert off_bg > 0.03 and at_bg > 0.2, f"model {off_bg:.3f}, background {at_bg:.3f}"

        text = page.locator("aside").inner_text()
        for s in ["Lego bulldozer <test>", "CC-BY-4.0", "heritage-nerf tests", "Bucket",
                  "The front bucket & its teeth.", "Cab", "Annotations (2)"]:
            assert s in text, s
        # the first anchor (on the model) is projected inside the viewer
        box = page.locator(".hn-marker").first.bounding_box()
        stage = page.locator("#hn-viewer").bounding_box()
        cx, cy = box["x"] + box["width"] / 2 - stage["x"], box["y"] + box["height"] / 2 - stage["y"]
        assert 0 < cx < stage["width"] and 0 < cy < stage["height"]
        # clicking an annotation with a camera moves the viewer there
        page.get_by_role("button", name="Cab").click()
        pos = page.evaluate(f"() => {frame_api}.getCamera().c2w.slice(12, 15)")
        assert np.allclose(pos, [3.0, -3.0, 2.0], atol=1e-4), pos
        assert not errors, errors
    finally:
        page.close()
