"""Viewer benchmark: frames per second of the web viewer in headless Chromium (software WebGL:
SwiftShader through ANGLE) at 800 x 800 for the lego asset, its triangle count, and the fps of a
plain textured mesh of the same triangles (one pass, no G-buffer, no MLP) as the ceiling.

Two measures per mode:

- ``sync``: ``heritageViewer.benchmark(N)``, N back-to-back frames with the camera orbiting, each
  finished with a 1-pixel readback (what the GPU can do, no vsync);
- ``loop``: the viewer's own render loop for a few seconds (what its fps read-out shows): one
  frame per animation frame, at most one in flight (fenced), so it counts finished frames.

The asset: ``--asset DIR``, else ``runs/demo-asset``, else ``runs/demo`` (``make demo``) baked into
``runs/demo-asset``. Writes section ``viewer`` of benchmarks/results.md unless ``--no-write``.

Usage::

    .venv/bin/python benchmarks/viewer_bench.py [--asset DIR] [--size 800] [--frames 20] [--no-write]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))
sys.path.insert(0, str(REPO / "benchmarks"))

from heritage_nerf.viewer import serve  # noqa: E402
from heritage_nerf.viewer.browser import launch, unavailable  # noqa: E402

MODES = (("rgb", "viewer (deferred, 2×2 supersampled G-buffer + MLP)"),
         ("plain", "plain textured mesh, same triangles (ceiling)"))

GL_INFO = """() => {
  const gl = document.createElement('canvas').getContext('webgl2');
  const ext = gl.getExtension('WEBGL_debug_renderer_info');
  return ext ? gl.getParameter(ext.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER);
}"""


def find_asset(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    baked = REPO / "runs" / "demo-asset"
    if (baked / "manifest.json").is_file():
        return baked
    run = REPO / "runs" / "demo"
    if not run.is_dir():
        sys.exit("no asset: pass --asset DIR, or run 'make demo' first (runs/demo)")
    from heritage_nerf.bake import bake_run

    print(f"baking {run} -> {baked}", flush=True)
    bake_run(run, baked, force=True)
    return baked


def measure(page, mode: str, frames: int, seconds: float) -> dict:
    page.evaluate("m => heritageViewer.setOutput(m)", mode)
    page.evaluate("heritageViewer.viewer.frameAll()")
    page.evaluate("heritageViewer.benchmark(2)")  # warm up (shader compile, uploads)
    ms = page.evaluate("n => heritageViewer.benchmark(n)", frames)
    time.sleep(seconds)  # the render loop keeps running
    s = page.evaluate("heritageViewer.stats()")
    return {"mode": mode, "sync_ms": ms, "sync_fps": 1000.0 / ms, "raf_fps": s["fps"],
            "triangles": s["triangles"], "draw_calls": s["drawCalls"], "size": f"{s['width']}×{s['height']}"}


def psnr_rows(browser, url: str, asset: Path, man: dict, views: list[int], size: int) -> list[tuple[int, float]]:
    """Browser canvas vs ``render_asset`` at ``size`` x ``size`` for test views of the asset's scene."""
    import io
    import math

    import numpy as np
    import torch
    from PIL import Image

    from heritage_nerf.data import load_scene
    from heritage_nerf.files import to_uint8
    from heritage_nerf.models.views import Camera
    from heritage_nerf.render import load_asset, render_asset

    scene = load_scene(man["source"]["data"], "test", 1)
    ref = load_asset(asset)
    page = browser.new_page(viewport={"width": size, "height": size}, device_scale_factor=1)
    page.goto(url + "?ui=0")
    page.evaluate("heritageViewer.ready")
    page.evaluate("heritageViewer.viewer.stop()")
    out = []
    for i in views:
        fy = float(scene.intrinsics[i][1]) * size / scene.height
        fov = math.degrees(2 * math.atan(size / (2 * fy)))
        c2w = scene.c2w[i].double()
        page.evaluate("([c, f]) => { heritageViewer.setCamera({c2w: c, fovY: f}); heritageViewer.renderFrame(); }",
                      [c2w.T.reshape(-1).tolist(), fov])
        got = np.asarray(Image.open(io.BytesIO(page.locator("canvas").screenshot())).convert("RGB"), np.float64)
        cam = Camera(c2w.float(), torch.tensor([fy, fy, size / 2, size / 2]), size, size)
        want = to_uint8(render_asset(ref, cam)["rgb"].clamp(0, 1)).astype(np.float64)
        out.append((i, 10 * math.log10(255.0 ** 2 / max(((got - want) ** 2).mean(), 1e-9))))
    page.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--asset", help="baked asset directory (default: the demo's)")
    ap.add_argument("--size", type=int, default=800, help="canvas side in pixels (default 800)")
    ap.add_argument("--frames", type=int, default=20, help="frames per sync measure (default 20)")
    ap.add_argument("--seconds", type=float, default=4.0, help="render-loop time per mode (default 4)")
    ap.add_argument("--psnr-views", default="0,3,7",
                    help="test views compared with the reference renderer ('' for none; default 0,3,7)")
    ap.add_argument("--psnr-size", type=int, default=200, help="image side for that comparison (default 200)")
    ap.add_argument("--no-write", action="store_true", help="print only; leave results.md alone")
    ap.add_argument("--json", help="also write the figures to this file")
    args = ap.parse_args()

    why = unavailable()
    if why:
        sys.exit(f"cannot run the browser: {why}")
    asset = find_asset(args.asset)
    man = json.loads((asset / "manifest.json").read_text())
    from playwright.sync_api import sync_playwright

    rows = []
    with serve(asset, "127.0.0.1", 0) as srv, sync_playwright() as pw:
        browser = launch(pw)
        page = browser.new_page(viewport={"width": args.size, "height": args.size}, device_scale_factor=1)
        t0 = time.perf_counter()
        page.goto(srv.url + "?ui=0")
        page.evaluate("heritageViewer.ready")
        load_s = time.perf_counter() - t0
        gl = page.evaluate(GL_INFO)
        for mode, _ in MODES:
            rows.append(measure(page, mode, args.frames, args.seconds))
            print(json.dumps(rows[-1]), flush=True)
        version = browser.version
        page.close()
        views = [int(v) for v in args.psnr_views.split(",") if v.strip()]
        psnrs = psnr_rows(browser, srv.url, asset, man, views, args.psnr_size) if views else []
        browser.close()

    label = dict(MODES)
    ceiling = rows[-1]["sync_fps"]
    src = man.get("source", {})
    lines = [
        f"Asset `{asset.name}` (run preset `{src.get('preset', '?')}`, step {src.get('step', '?')}, "
        f"{Path(str(src.get('data', '?'))).name} at downscale {src.get('downscale', '?')}): "
        f"{man['counts'].get('kept', '?')} quads, {rows[0]['triangles']:,} triangles, "
        f"{len(man['pages'])} page(s), {man.get('total_mb', '?')} MB; loaded and first frame drawn in {load_s:.1f} s.",
        f"Chromium {version} headless, WebGL renderer `{gl}`; {os.cpu_count()} CPU cores ({platform.machine()}), "
        "shared with other work.",
        "",
        "| what | canvas | triangles | draw calls | ms / frame (sync) | fps (sync) | fps (render loop) | of ceiling |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {label[r['mode']]} | {r['size']} | {r['triangles']:,} | {r['draw_calls']} | "
                     f"{r['sync_ms']:.0f} | {r['sync_fps']:.2f} | {r['raf_fps']:.2f} | "
                     f"{100 * r['sync_fps'] / ceiling:.0f} % |")
    lines += ["", "sync: back-to-back frames with a 1-pixel readback each (orbiting camera); render loop: "
              "the viewer's own fenced requestAnimationFrame loop, what its fps read-out shows. "
              "Software rendering: a GPU is far faster; "
              "the ratio to the ceiling is the meaningful figure here."]
    if psnrs:
        lines += ["", f"Browser canvas vs reference renderer (`render_asset`), test views at "
                  f"{args.psnr_size}×{args.psnr_size}: "
                  + ", ".join(f"view {i}: {p:.1f} dB" for i, p in psnrs) + "."]
    md = "\n".join(lines)
    print(md)
    if args.json:
        Path(args.json).write_text(json.dumps({"asset": str(asset), "rows": rows, "gl": gl}, indent=2))
    if not args.no_write:
        from results import update_section

        update_section("viewer", md, "Web viewer (headless Chromium, software WebGL)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
