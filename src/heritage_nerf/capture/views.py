"""``views.json``: the cameras a scene was photographed from, for the viewer and the web app.

The viewer opens at the first training camera (where the photos were taken, which is where a
forward-facing or few-photo model looks right), lists every camera in a "views" menu and keeps
its orbit within limits that fit the scene kind (docs/viewer.md). The file sits beside a baked
asset (the platform writes it after the bake; ``hnerf bake`` too), in the asset's world space,
which is the scene's::

    {"format": "heritage-nerf-views", "version": 1, "kind": "object" | "unbounded" | "forward" | "room",
     "up": [0, 0, 1], "target": [x, y, z],
     "views": [{"name", "split": "train" | "test", "c2w": [16, column-major, OpenGL axes],
                "fovY": degrees, "width", "height", optional "label" (the photo's name as uploaded)}]}

``target`` is the point the cameras look at: the median of the scene's sparse points when it has
them, else the point nearest every camera's optical axis.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from heritage_nerf.files import write_atomic

FORMAT = "heritage-nerf-views"
VERSION = 1
FILE = "views.json"


def look_target(c2w: np.ndarray, points: np.ndarray | None = None) -> np.ndarray:
    """``[3]`` point the cameras ``c2w [N, 4, 4]`` (OpenGL: looking along -z) look at."""
    if points is not None and len(points) >= 10:
        return np.median(points[:, :3], axis=0)
    origins, dirs = c2w[:, :3, 3], -c2w[:, :3, 2]
    dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    # least squares: sum_i |(I - d d^T)(x - o_i)|^2, with a small pull towards the cameras' centre
    # so near-parallel axes (a forward-facing capture) stay well posed
    a, b = np.zeros((3, 3)), np.zeros(3)
    for o, d in zip(origins, dirs):
        m = np.eye(3) - np.outer(d, d)
        a += m
        b += m @ o
    centre = origins.mean(0) + dirs.mean(0) * max(1e-3, float(np.linalg.norm(origins - origins.mean(0), axis=1).mean()))
    lam = 1e-3 * len(origins)
    return np.linalg.solve(a + lam * np.eye(3), b + lam * centre)


def scene_views(scene_dir, downscale: int = 1, kind: str | None = None, labels: dict | None = None) -> dict:
    """The ``views.json`` content of the scene at ``scene_dir`` (training views first, in the
    scene's order; then the held-out ones). ``labels``: ``{image name: what to call it}`` (the
    platform's upload names), written as each view's ``label``."""
    from heritage_nerf.data import SceneError, load_scene

    scene_dir = Path(scene_dir)
    views, all_c2w, k = [], [], None
    for split in ("train", "test"):
        try:
            scene = load_scene(scene_dir, split, int(downscale))
        except SceneError:
            if split == "train":
                raise
            continue
        if k is None:
            k = kind or scene.kind
        files = scene.meta.get("files")
        h, w = scene.height, scene.width
        for i in range(scene.num_images):
            m = scene.c2w[i].double().numpy()
            fy = float(scene.intrinsics[i, 1])
            views.append({"name": scene.names[i], "split": split, "c2w": [round(x, 6) for x in m.T.reshape(-1)],
                          "fovY": round(math.degrees(2 * math.atan(h / (2 * fy))), 4), "width": w, "height": h})
            if files:
                views[-1]["file"] = files[i]
            if labels and scene.names[i] in labels:
                views[-1]["label"] = str(labels[scene.names[i]])
            all_c2w.append(m)
    points = None
    if (scene_dir / "sparse_points.npy").is_file():
        points = np.load(scene_dir / "sparse_points.npy")
    target = look_target(np.stack(all_c2w), points)
    return {"format": FORMAT, "version": VERSION, "kind": k or "object", "up": [0.0, 0.0, 1.0],
            "target": [round(float(x), 6) for x in target], "views": views}


def write_views(asset_dir, scene_dir, downscale: int = 1, kind: str | None = None, labels: dict | None = None) -> Path:
    """Write ``asset_dir/views.json`` for the scene (atomically); returns its path."""
    path = Path(asset_dir) / FILE
    v = scene_views(scene_dir, downscale, kind, labels)
    for view in v["views"]:
        view.pop("file", None)  # the scene's own layout: not the asset's business
    write_atomic(path, json.dumps(v, indent=1).encode())
    return path
