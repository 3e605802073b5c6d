"""Fixtures of the viewer tests: a hand-made asset directory (no training) for the server tests, and
one headless Chromium for every browser test (Playwright's sync API allows one instance per thread)."""

from __future__ import annotations

import json

import numpy as np
import pytest


def make_quad_asset(root, P: int = 3, f0=None, f1=None, mlp=None, texel_filter: str = "nearest", sky=None):
    """A valid one-quad asset (see tests/render/test_render_asset.py for the layout): the quad
    over [-1, 1]^2 at z = 0, feature patches ``f0, f1 [1, P, P, 4]`` uint8 (default uniform),
    ``mlp`` an 11 -> 3 ``mlp.json`` dict (default identity on features 0-2). ``sky``: ``(half,
    f0 [6, P, P, 4], f1 [6, P, P, 4])`` adds a sky page (docs/asset-format.md, "The sky"): the
    cube ``[-half, half]^3`` as one quad per face, faces in models/sky's order."""
    from heritage_nerf.bake import atlas
    from heritage_nerf.bake import manifest as mf
    from heritage_nerf.bake.bundle import write_asset
    from heritage_nerf.bake.mesh import mesh_bytes
    from heritage_nerf.bake.textures import rgba_png

    corners = np.array([[[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]])
    f0 = np.full((1, P, P, 4), 100, np.uint8) if f0 is None else f0
    f1 = np.full((1, P, P, 4), 50, np.uint8) if f1 is None else f1
    mlp = mlp or {"0_weights": np.eye(11, 3).tolist(), "0_bias": [0.0, 0.0, 0.0], "obj_num": 1}
    groups = [(corners, f0, f1)]
    if sky is not None:
        import torch

        from heritage_nerf.models import sky as sk

        cube = sk.face_quads(sk.Sky(torch.zeros(3), float(sky[0]), 2), 1)[0].numpy()
        groups.append((cube, sky[1], sky[2]))
    plan = atlas.plan_groups([len(g[0]) for g in groups], P, 64)
    pages, files = [], {}
    for pg, (c, g0, g1) in zip(plan, groups):
        names = mf.page_files(pg.index)
        mesh, n_vertices = mesh_bytes(c)
        files[names["mesh"]] = mesh
        files[names["feat0"]] = rgba_png(atlas.page_image(pg, g0))
        files[names["feat1"]] = rgba_png(atlas.page_image(pg, g1))
        pages.append({**names, "quads": pg.count, "vertices": n_vertices, "width": pg.width, "height": pg.height,
                      **({"sky": True} if pg.index > 0 else {})})
    files["mlp.json"] = json.dumps(mlp).encode()
    n = sum(len(g[0]) for g in groups)
    man = mf.build_manifest(pages=pages, grid=1, scene_box=[[-1, -1, -1], [1, 1, 1]], centre=[0, 0, 0],
                            half=1.0, patch=P, mlp={"file": "mlp.json", "layers": [11, 3]},
                            background=[1.0, 1.0, 1.0], supersample=2,
                            counts={"kept": n, "triangles": 2 * n, "sky": n - 1},
                            source={}, sizes={k: len(v) for k, v in files.items()}, texel_filter=texel_filter)
    files["manifest.json"] = json.dumps(man).encode()
    return write_asset(root, files)


def psnr_u8(a: np.ndarray, b: np.ndarray) -> float:
    """PSNR (dB) between two uint8 images of one shape."""
    mse = float(((a.astype(np.float64) - b.astype(np.float64)) ** 2).mean()) / 255.0 ** 2
    return 10 * float(np.log10(1 / max(mse, 1e-12)))


def viewer_shots(browser, root, c2ws, fov: float, size: int, picks: list | None = None) -> list[np.ndarray]:
    """The viewer (``?ui=0``) serving ``root`` in ``browser``: an ``[size, size, 3]`` uint8 canvas
    screenshot from each ``c2w`` (``[4, 4]``, OpenGL axes) at vertical ``fov`` degrees. With
    ``picks`` (a list), after the first view ``heritageViewer.pick`` at the canvas's corner (2, 2)
    and at its centre are appended to it. Fails on any page error."""
    import io

    from PIL import Image

    from heritage_nerf.viewer import serve

    shots = []
    with serve(root, "127.0.0.1", 0) as s:
        page = browser.new_page(viewport={"width": size, "height": size}, device_scale_factor=1)
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        try:
            page.goto(s.url + "?ui=0")
            page.evaluate("window.heritageViewer.ready")
            show = "([c, f]) => { heritageViewer.setCamera({c2w: c, fovY: f}); heritageViewer.renderFrame(); }"
            for c2w in c2ws:
                page.evaluate(show, [c2w.T.reshape(-1).tolist(), fov])
                png = page.locator("canvas").screenshot()
                shots.append(np.asarray(Image.open(io.BytesIO(png)).convert("RGB")))
                if picks is not None and len(shots) == 1:
                    c = size // 2
                    picks += [page.evaluate(f"heritageViewer.pick({x}, {y})") for x, y in ((2, 2), (c, c))]
        finally:
            page.close()
    assert not errors, errors
    return shots


@pytest.fixture
def quad_asset(tmp_path):
    return make_quad_asset(tmp_path / "quad")


