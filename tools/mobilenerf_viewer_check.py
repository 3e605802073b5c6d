"""Render a MobileNeRF export in the real published viewer and compare it with our reference
renderer (a manual check, not a test: the viewer is Google's code and is not shipped here).

    python tools/mobilenerf_viewer_check.py ASSET_DIR --viewer-html view_synthetic.html \\
        --three node_modules/three [--data samples/lego_100] [--views 0 3 5 7] [--size 200]

You provide ``view_synthetic.html`` (google-research/jax3d, projects/mobilenerf) and three.js 0.160
(``npm install three@0.160.0``). In a temporary folder, the script exports ASSET_DIR with
``--viewer synthetic`` as ``lego_phone/`` and writes a copy of the page. The copy imports the local
three.js through an import map, has a smaller canvas (``--size``) and exposes its camera to the
script. The script serves the folder with ``python -m http.server`` and puts the viewer's camera
at each test camera (mapped by ``world_to_export``). It prints the PSNR of the canvas against
``render_asset``, over all pixels and over interior pixels (all four sub-samples covered).
"""

from __future__ import annotations

import argparse
import io
import json
import math
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def patched_page(html: str, size: int) -> str:
    """The viewer page with local three.js, a ``size`` x ``size`` canvas and a camera hook."""
    for spec, local in (("three?module", "three/build/three.module.js"),
                        ("three/examples/jsm/capabilities/WebGL.js?module", "three/examples/jsm/capabilities/WebGL.js"),
                        ("three/examples/jsm/loaders/OBJLoader.js?module", "three/examples/jsm/loaders/OBJLoader.js"),
                        ("three/examples/jsm/controls/OrbitControls.js?module",
                         "three/examples/jsm/controls/OrbitControls.js")):
        html = html.replace(f"https://unpkg.com/{spec}", f"./{local}")
    html = html.replace("const preset_size_w = 800;", f"const preset_size_w = {size};")
    html = html.replace("const preset_size_h = 800;", f"const preset_size_h = {size};")
    hook = "controls = new OrbitControls(camera, renderer.domElement);"
    if hook not in html:
        raise SystemExit("this is not the view_synthetic.html this script knows (no OrbitControls line)")
    html = html.replace(hook, hook + " window.mnCamera = camera; window.mnControls = controls;")
    importmap = '<script type="importmap">{"imports": {"three": "./three/build/three.module.js"}}</script>\n'
    return importmap + html + '\n<style>#info { display: none; }</style>\n'


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("asset")
    ap.add_argument("--viewer-html", required=True, type=Path)
    ap.add_argument("--three", required=True, type=Path, help="the three@0.160 package folder")
    ap.add_argument("--data", default="samples/lego_100")
    ap.add_argument("--views", type=int, nargs="+", default=[0, 3, 5, 7])
    ap.add_argument("--size", type=int, default=200)
    args = ap.parse_args()

    import torch
    from PIL import Image
    from playwright.sync_api import sync_playwright

    from heritage_nerf.data import load_scene
    from heritage_nerf.export.mobilenerf import mobilenerf_files
    from heritage_nerf.export.mobilenerf_check import export_camera
    from heritage_nerf.export.output import write_tree
    from heritage_nerf.models.views import Camera, scene_camera
    from heritage_nerf.render import load_asset, render_asset
    from heritage_nerf.viewer.browser import launch

    root = Path(tempfile.mkdtemp(prefix="mn-viewer-"))
    write_tree(root / "lego_phone", mobilenerf_files(args.asset, "synthetic"))
    shutil.copytree(args.three, root / "three")
    (root / "view.html").write_text(patched_page(args.viewer_html.read_text(), args.size))
    info = json.loads((root / "lego_phone" / "export.json").read_text())
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    srv = subprocess.Popen([sys.executable, "-m", "http.server", str(port), "--bind", "127.0.0.1"], cwd=root,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    asset, scene, n = load_asset(args.asset), load_scene(args.data, "test", 1), args.size
    try:
        time.sleep(1)
        with sync_playwright() as pw:
            browser = launch(pw)
            page = browser.new_page(viewport={"width": 2 * n, "height": 2 * n})
            page.goto(f"http://127.0.0.1:{port}/view.html?obj=lego")
            page.wait_for_timeout(4000)
            for i in args.views:
                cam = scene_camera(scene, i)
                fov = math.degrees(2 * math.atan(scene.height / 2 / float(cam.intrinsics[1])))
                f = n / 2 / math.tan(math.radians(fov) / 2)
                cam = Camera(cam.c2w, torch.tensor([f, f, n / 2, n / 2]), n, n)
                ce = export_camera(cam, info["world_to_export"])
                pos = (ce.c2w[:3, 3] * 0.1).tolist()  # the viewer scales the object by 0.1
                tgt = (ce.c2w[:3, 3] * 0.1 - 0.04 * ce.c2w[:3, 2]).tolist()
                page.evaluate("([p, t, fov]) => { mnCamera.fov = fov; mnCamera.updateProjectionMatrix();"
                              " mnCamera.position.set(...p); mnControls.target.set(...t); mnControls.update(); }",
                              [pos, tgt, fov])
                page.wait_for_timeout(500)
                png = page.locator("canvas").screenshot()
                got = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.float64) / 255
                ref = render_asset(asset, cam)
                rgb, interior = ref["rgb"].numpy(), ref["acc"].numpy() > 0.999

                def psnr(m):
                    return 10 * math.log10(1 / max(float(((got - rgb)[m] ** 2).mean()), 1e-12))

                print(f"view {i}: all pixels {psnr(np.ones_like(interior)):.2f} dB, "
                      f"interior {psnr(interior):.2f} dB")
            browser.close()
    finally:
        srv.terminate()
        shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
