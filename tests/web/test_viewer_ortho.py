"""True orthographic views (issue 31, item 2) in real Chromium on two upright panels at different
depths (strip_asset.FACADE): the front view draws through a three.js OrthographicCamera, so two
edges 1.000 m apart across the view read 1.000 m whatever their depth, the scale bar is exact, and
the PNG export carries its px per metre in its name and its tEXt chunk; a perspective view or a
zero-size export is refused with a message and nothing downloaded."""

from __future__ import annotations

import io
import re

import numpy as np
import pytest
from strip_asset import FACADE, H, W, grey, make_facade_asset

from heritage_nerf.viewer.browser import unavailable

_WHY = unavailable()
pytestmark = pytest.mark.skipif(_WHY is not None, reason=f"browser tests need Chromium + playwright: {_WHY}")

MPU = 0.5  # metres per unit of the test asset

READ_ROW = """(y) => { const v = heritageViewer.viewer; v.renderFrame(); const gl = v.renderer.getContext();
  const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight, px = new Uint8Array(4 * w);
  gl.readPixels(0, h - 1 - y, w, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
  return Array.from(px); }"""


def left_edges(row: np.ndarray) -> list[float]:
    """Sub-pixel left edges of the two panels along a row of grey values (white background): each
    pixel's coverage ``(255 - v) / (255 - panel grey)``, and a panel starting at x covers
    ``1 - (x - i)`` of its first pixel i."""
    out = []
    for *_, b in FACADE:
        g = 255 * grey(b)
        near = np.abs(row - g) < 3  # pixels fully on this panel
        first = int(np.argmax(near))
        cov = float(np.clip((255 - row[first - 1]) / (255 - g), 0, 1))  # the partly covered pixel before it
        out.append(first - cov)
    return out


@pytest.fixture(scope="module")
def facade(tmp_path_factory):
    return make_facade_asset(tmp_path_factory.mktemp("facade") / "asset",
                             scale={"metres_per_unit": MPU, "method": "length", "residual": None, "note": "test"})


def test_front_view_is_orthographic_with_an_exact_scale_bar_and_png(browser, facade):
    from PIL import Image

    from heritage_nerf.viewer import serve

    with serve(facade, "127.0.0.1", 0) as s:
        page = browser.new_page(viewport={"width": W, "height": H}, device_scale_factor=1, accept_downloads=True)
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(s.url)
        page.evaluate("window.heritageViewer.ready")
        page.get_by_role("button", name="Inspect").click()
        assert page.locator(".hv-ortho-export").is_disabled()  # perspective: no single scale
        page.locator(".hv-ortho-front").click()
        assert page.evaluate("() => heritageViewer.viewer.viewCamera.isOrthographicCamera") is True
        row = np.array(page.evaluate(READ_ROW, H // 2), float).reshape(-1, 4)[:, 0]
        a, b = left_edges(row)
        bar_px = page.evaluate("() => document.querySelector('.hv-scalebar-bar').getBoundingClientRect().width")
        value, unit = page.locator(".hv-scalebar span").inner_text().split()
        bar_m = float(value) * {"mm": 1e-3, "cm": 1e-2, "m": 1.0}[unit]
        ppm = bar_px / bar_m  # the bar's own scale: px per metre
        # the near panel's and the far panel's left edges: 1.000 m apart across the view
        assert (b - a) / ppm == pytest.approx(1.000, rel=0.005)
        # both panels (0.4 units wide each, 1.6 units apart in depth) are drawn the same width
        half = np.arange(W) < W / 2  # the near panel is on the left, the far one on the right
        widths = [float(np.clip((255 - row[side]) / (255 - 255 * grey(bb)), 0, 1).sum())
                  for side, (*_, bb) in zip((half, ~half), FACADE)]
        assert widths[0] == pytest.approx(widths[1], abs=0.5)
        assert widths[0] == pytest.approx(0.4 * MPU * ppm, abs=0.5)
        # picking is exact in the orthographic view: the panels at their own depths
        for x, want_y in ((a + 20, -0.8), (b + 20, 0.8)):
            hit = page.evaluate("([x, y]) => heritageViewer.pick(x, y)", [x, H // 2])
            assert hit["point"][1] == pytest.approx(want_y, abs=1e-3)
        # the PNG: its scale in the name and in the tEXt chunk, the bar's length at that scale
        with page.expect_download() as dl:
            page.locator(".hv-ortho-export").click()
        d = dl.value
        m = re.fullmatch(r"front-(\d+\.\d)px-per-m\.png", d.suggested_filename)
        assert m, d.suggested_filename
        png = Image.open(io.BytesIO(open(d.path(), "rb").read()))
        png_ppm = float(png.text["px_per_metre"])
        assert float(m.group(1)) == pytest.approx(png_ppm, abs=0.05)
        assert png.size == (W, H)
        assert bar_px == pytest.approx(bar_m * png_ppm, abs=0.1)
        # hand-computed: the view is 2.2 radii high, radius = |(2.4, 1.6, 1.0)| / 2
        radius = np.linalg.norm([2.4, 1.6, 1.0]) / 2
        assert png_ppm == pytest.approx(H / (2 * 1.1 * radius) / MPU, rel=1e-4)
        # the exported pixels read the same 1.000 m
        prow = np.asarray(png.convert("RGB"), float)[H // 2, :, 0]
        pa, pb = left_edges(prow)
        assert (pb - pa) / png_ppm == pytest.approx(1.000, rel=0.005)
        # refused, nothing downloaded: a zero-size export, and any export from a perspective view
        downloads: list = []
        page.on("download", downloads.append)
        msg = page.evaluate("() => { try { heritageViewer.exportView({width: 0, height: 300}); return null; }"
                            " catch (e) { return e.message; } }")
        assert msg and "0 × 300 px" in msg and "Nothing was exported" in msg
        page.locator(".hv-ortho-off").click()
        assert page.evaluate("() => heritageViewer.viewer.viewCamera.isPerspectiveCamera") is True
        msg = page.evaluate("() => { try { heritageViewer.exportView(); return null; } catch (e) { return e.message; } }")
        assert msg and "orthographic" in msg
        page.wait_for_timeout(300)
        assert downloads == []
        assert not errors, errors
        page.close()
