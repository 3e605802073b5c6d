"""Chromium screenshots of a baked real scene in the web viewer: from a held-out camera and from
a view halfway between two training photos (issue 28: "no streaks, no shards: look at them").

The viewer (heritage_nerf.viewer, software WebGL in headless Chromium) is set to each camera with
``heritageViewer.setCamera``; the halfway camera interpolates the two training cameras nearest
the held-out one (position linearly, rotation by slerp). The picture is one row: the held-out
photo, the viewer from its camera, the viewer from the halfway camera.

Usage::

    .venv/bin/python benchmarks/real_viewer_shots.py ASSET --out benchmarks/figures/real_fox_viewer.png
"""

from __future__ import annotations

import argparse
import io
import json
import math
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))


def _slerp(r0, r1, a: float):
    """Rotation matrices ``[3, 3]`` interpolated along the geodesic (torch, float64)."""
    import torch

    rel = r0.T @ r1
    angle = math.acos(max(-1.0, min(1.0, (float(torch.trace(rel)) - 1) / 2)))
    if angle < 1e-8:
        return r0.clone()
    w = torch.tensor([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]], dtype=rel.dtype)
    w = w / (2 * math.sin(angle))
    k = torch.tensor([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]], dtype=rel.dtype)
    th = a * angle
    return r0 @ (torch.eye(3, dtype=rel.dtype) + math.sin(th) * k + (1 - math.cos(th)) * (k @ k))


def halfway_camera(train_c2w, target_c2w):
    """``[4, 4]``: halfway between the two training cameras nearest ``target_c2w``."""
    import torch

    d = (train_c2w[:, :3, 3] - target_c2w[:3, 3]).norm(dim=-1)
    i, j = d.argsort()[:2].tolist()
    a, b = train_c2w[i].double(), train_c2w[j].double()
    out = torch.eye(4, dtype=torch.float64)
    out[:3, :3] = _slerp(a[:3, :3], b[:3, :3], 0.5)
    out[:3, 3] = 0.5 * (a[:3, 3] + b[:3, 3])
    return out, (i, j)


def shots(asset: Path, view: int = 0, data: str | None = None, downscale: int | None = None) -> dict:
    """``{"image": [H, 3W, 3] uint8, "pair": (i, j), "view": view}`` (needs Chromium)."""
    import numpy as np
    from PIL import Image
    from playwright.sync_api import sync_playwright

    from heritage_nerf.data import load_scene
    from heritage_nerf.files import to_uint8
    from heritage_nerf.viewer import serve
    from heritage_nerf.viewer.browser import launch, unavailable

    why = unavailable()
    if why:
        raise RuntimeError(f"cannot run the browser: {why}")
    man = json.loads((asset / "manifest.json").read_text())
    src = man["source"]
    data = data or src["data"]
    ds = downscale or int(src.get("downscale", 1))
    test = load_scene(data, "test", ds)
    train = load_scene(data, "train", ds)
    w, h = test.width, test.height
    fy = float(test.intrinsics[view][1])
    fov = math.degrees(2 * math.atan(h / (2 * fy)))
    half, pair = halfway_camera(train.c2w.double(), test.c2w[view].double())
    cams = [test.c2w[view].double(), half]
    row = [to_uint8(test.images[view])]
    with serve(asset, "127.0.0.1", 0) as srv, sync_playwright() as pw:
        browser = launch(pw)
        page = browser.new_page(viewport={"width": w, "height": h}, device_scale_factor=1)
        page.goto(srv.url + "?ui=0")
        page.evaluate("heritageViewer.ready")
        page.evaluate("heritageViewer.viewer.stop()")
        for c2w in cams:
            page.evaluate("([c, f]) => { heritageViewer.setCamera({c2w: c, fovY: f}); heritageViewer.renderFrame(); }",
                          [c2w.T.reshape(-1).tolist(), fov])
            got = Image.open(io.BytesIO(page.locator("canvas").screenshot())).convert("RGB").resize((w, h))
            row.append(np.asarray(got, np.uint8))
        browser.close()
    return {"image": np.concatenate(row, 1), "pair": pair, "view": view}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("asset")
    ap.add_argument("--out", required=True)
    ap.add_argument("--view", type=int, default=0, help="held-out view (default 0)")
    args = ap.parse_args()
    from heritage_nerf.files import png_bytes, write_atomic

    res = shots(Path(args.asset), args.view)
    write_atomic(Path(args.out), png_bytes(res["image"]))
    print(f"{args.out}: held-out view {res['view']}, halfway between training photos {res['pair']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
