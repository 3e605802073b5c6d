"""A hand-made asset for the inspection tools' browser tests (tests/web/test_viewer_measure.py,
tests/app/test_app_measure.py): four quads, a scale and a crafted evidence map, and the top
camera the tests look through."""

from __future__ import annotations

import json
import math

import numpy as np

W, H = 900, 600
P = 3
LOW, TOP_F = 100, 200  # feature bytes of the ground quads and of the raised one
VIEWS = [1, 3, 9, 0]  # evidence: views of each quad (red, yellow, none, red)
PXU = [40, 100, 400, 7]  # best px per unit of each quad
EYE, FOV = (0.0, 0.0, 3.0), 60.0


def grey(b: int) -> float:
    """The asset's MLP (identity + sigmoid) on feature byte b: the rendered grey in 0..1."""
    return 1.0 / (1.0 + math.exp(-b / 255.0))


def _asset_files(quads, feature_bytes, scale):
    """``(files, manifest, page)`` of an asset of ``quads`` (each 4 corners V00, V10, V11, V01)
    whose quad i has feat0 byte ``feature_bytes[i]`` (so it renders ``grey(byte)``)."""
    from heritage_nerf.bake import atlas
    from heritage_nerf.bake import manifest as mf
    from heritage_nerf.bake.mesh import mesh_bytes
    from heritage_nerf.bake.textures import rgba_png

    pg = atlas.plan_pages(len(quads), P, 64)[0]
    f0 = np.array(feature_bytes, np.uint8)[:, None, None, None] * np.ones((1, P, P, 4), np.uint8)
    f1 = np.full((len(quads), P, P, 4), 50, np.uint8)
    mlp = {"0_weights": np.eye(11, 3).tolist(), "0_bias": [0.0, 0.0, 0.0], "obj_num": 1}
    mesh, n_vertices = mesh_bytes(np.array(quads, float))
    pages = [{**mf.page_files(0), "quads": len(quads), "vertices": n_vertices, "width": pg.width, "height": pg.height}]
    files = {"shape0.mesh.bin": mesh,
             "shape0.pngfeat0.png": rgba_png(atlas.page_image(pg, f0)),
             "shape0.pngfeat1.png": rgba_png(atlas.page_image(pg, f1)),
             "mlp.json": json.dumps(mlp).encode()}
    man = mf.build_manifest(pages=pages, grid=1, scene_box=[[-2, -2, -2], [2, 2, 2]], centre=[0, 0, 0],
                            half=2.0, patch=P, mlp={"file": "mlp.json", "layers": [11, 3]},
                            background=[1.0, 1.0, 1.0], supersample=2,
                            counts={"kept": len(quads), "triangles": 2 * len(quads)},
                            source={}, sizes={k: len(v) for k, v in files.items()}, scale=scale)
    return files, man, pg


def make_strip_asset(root, scale=None, evidence=True):
    """Four quads: three on z = 0 (x in [-1.5, -0.5], [-0.5, 0.5], [0.5, 1.5], y in [-0.5, 0.5])
    and one at z = 0.5 over the middle one (x in [-0.1, 0.4]); optional scale and evidence map (the manifest's
    ``evidence``: one RGBA8 texel per patch, R views, G,B px/unit x 4, A 255)."""
    from heritage_nerf.bake.bundle import write_asset
    from heritage_nerf.bake.textures import rgba_png

    quads = [[[x0, -0.5, z], [x1, -0.5, z], [x1, 0.5, z], [x0, 0.5, z]]
             for x0, x1, z in ((-1.5, -0.5, 0.0), (-0.5, 0.5, 0.0), (0.5, 1.5, 0.0), (-0.1, 0.4, 0.5))]
    files, man, pg = _asset_files(quads, [LOW, LOW, LOW, TOP_F], scale)
    if evidence:
        ev = np.zeros((pg.rows, pg.cols, 4), np.uint8)  # cols x rows = (W/P) x (H/P), row 0 at the top
        for j, (v, pxu) in enumerate(zip(VIEWS, PXU)):
            q = pxu * 4
            ev[j // pg.cols, j % pg.cols] = [v, q >> 8, q & 255, 255]
        files["shape0.evidence.png"] = rgba_png(ev)
        man["evidence"] = {"pages": ["shape0.evidence.png"], "views_channel": "r", "px_per_unit": "(g*256+b)/4",
                           "train_views": 12, "downscale": 1}
    files["manifest.json"] = json.dumps(man).encode()
    return write_asset(root, files)


FACADE = ((-1.2, -0.8, -0.8, 100), (0.8, 1.2, 0.8, 200))
"""Two upright panels (x0, x1, y, feature byte), z in [-0.5, 0.5]: the near one (y = -0.8) on the
left, the far one (y = 0.8) on the right; their left edges are 2 units (1.000 m at 0.5 m per
unit) apart across the view and 1.6 units apart in depth seen from the front (along +y)."""


def make_facade_asset(root, scale=None):
    """The two panels of :data:`FACADE` (no evidence map), for the orthographic views' tests."""
    from heritage_nerf.bake.bundle import write_asset

    quads = [[[x0, y, -0.5], [x1, y, -0.5], [x1, y, 0.5], [x0, y, 0.5]] for x0, x1, y, _ in FACADE]
    files, man, _ = _asset_files(quads, [b for *_, b in FACADE], scale)
    files["manifest.json"] = json.dumps(man).encode()
    return write_asset(root, files)


def look_down(eye):
    """Column-major c2w looking down -z from ``eye``, image up +y."""
    m = np.eye(4)
    m[:3, 3] = eye
    return m.T.reshape(-1).tolist()


def to_pixel(x: float, y: float) -> tuple[int, int]:
    """CSS pixel of world point (x, y, 0) from the top camera (for choosing where to click)."""
    t = math.tan(math.radians(FOV / 2)) * EYE[2]
    return round(W / 2 + x / (t * W / H) * W / 2), round(H / 2 - y / t * H / 2)




def to_pixel_in(rect: dict, x: float, y: float) -> tuple[float, float]:
    """Page pixel of world point (x, y, 0) from the top camera in a canvas at ``rect`` (x, y, width, height)."""
    t = math.tan(math.radians(FOV / 2)) * EYE[2]
    w, h = rect["width"], rect["height"]
    return round(rect["x"] + w / 2 + x / (t * w / h) * w / 2), round(rect["y"] + h / 2 - y / t * h / 2)


PHOTOS = (("IMG_A.JPG", (-1.0, 0.0, 3.0)), ("IMG_B.JPG", (1.0, 0.0, 3.0)))
"""Two training photos over the strip (name, eye), both looking straight down."""


def write_strip_regions(asset_dir):
    """The strip's weak-region list and thumbnails (measure/weak_list.py, as the bake stage writes
    them) from :data:`PHOTOS`: quads with at most 1 view, single quads count. Returns the list."""
    import torch

    from heritage_nerf.files import write_atomic
    from heritage_nerf.measure.weak_list import WEAK_REGIONS, region_files
    from heritage_nerf.models.views import Camera
    from heritage_nerf.render import load_asset

    f = 30 / math.tan(math.radians(FOV / 2))
    cams = [Camera(torch.tensor(np.array(look_down(eye)).reshape(4, 4).T, dtype=torch.float32),
                   torch.tensor([f, f, 45.0, 30.0]), 90, 60) for _, eye in PHOTOS]
    files = region_files(load_asset(asset_dir), cams, [n for n, _ in PHOTOS], max_views=1, min_quads=1)
    for name in sorted(files, key=lambda n: n == WEAK_REGIONS):
        write_atomic(asset_dir / name, files[name])
    return json.loads(files[WEAK_REGIONS])
