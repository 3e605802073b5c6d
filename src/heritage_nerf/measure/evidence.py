"""Reading an asset's evidence map (bake/evidence): per-quad views and sampling, the weakly seen
regions a second visit should photograph, and how held-out error follows the view count."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from heritage_nerf.bake import evidence as fmt


class EvidenceError(ValueError):
    """The asset has no (readable) evidence map; the message says what to do."""


@dataclass
class QuadEvidence:
    """Per baked quad, in page order (the order ``render_asset(..., quads=True)`` indexes)."""

    views: np.ndarray
    """``[Q]`` int: training photos that saw the quad as their first opaque surface."""
    px_per_unit: np.ndarray
    """``[Q]`` float: their best sampling, pixels per scene unit (training downscale)."""
    centres: np.ndarray
    """``[Q, 3]`` world centre of each quad."""
    sky: np.ndarray | None = None
    """``[Q]`` bool: the quad is on one of the sky's pages (no photo measures the sky: the
    report's shares and the weak regions leave these out); ``None``: no sky."""

    def measured(self) -> np.ndarray:
        """``[Q]`` bool: the scene's quads, the ones a photo can measure (all but the sky's)."""
        return np.ones(len(self.views), bool) if self.sky is None else ~self.sky

    def weak(self, max_views: int) -> np.ndarray:
        """``[Q]`` bool: the scene's quads seen by at most ``max_views`` training photos."""
        return (self.views <= max_views) & self.measured()


def read_evidence(asset) -> QuadEvidence:
    """The evidence of a loaded asset (``render.load_asset``)."""
    from PIL import Image

    man = asset.manifest
    ev = man.get("evidence")
    if not ev:
        raise EvidenceError(f"{asset.root} has no evidence map (baked before it existed): bake it again")
    views, ppu, sky = [], [], []
    P = int(man["patch"])
    for page, name in zip(man["pages"], ev["pages"]):
        path = asset.root / name
        if not path.is_file():
            raise EvidenceError(f"{asset.root}: {name} is missing; bake the asset again")
        img = np.asarray(Image.open(path).convert("RGBA"))
        want = (int(page["height"]) // P, int(page["width"]) // P)
        if img.shape[:2] != want:
            raise EvidenceError(f"{name} is {img.shape[1]}x{img.shape[0]}, the page needs {want[1]}x{want[0]}")
        n, p, _ = fmt.decode(img)
        q = int(page["quads"])
        views.append(n.reshape(-1)[:q])
        ppu.append(p.reshape(-1)[:q])
        sky.append(np.full(q, bool(page.get("sky"))))
    t0 = asset.triangles.reshape(-1, 2, 3, 3)[:, 0]  # T0 = (V00, V10, V11): the quad's centre is mid V00..V11
    centres = 0.5 * (t0[:, 0] + t0[:, 2])
    sky = np.concatenate(sky)
    return QuadEvidence(np.concatenate(views), np.concatenate(ppu), centres.double().cpu().numpy(),
                        sky if sky.any() else None)


def heldout_error(asset, cameras, photos) -> tuple[np.ndarray, np.ndarray]:
    """Per quad, the held-out squared colour error of the pixels it shows: ``(sum_err [Q],
    samples [Q])``. A pixel's error counts for each covered sub-sample, on that sub-sample's
    quad (a pixel shared by two quads splits between them). ``photos``: ``[H, W, 3]`` in [0, 1]."""
    from heritage_nerf.render import render_asset

    Q = asset.triangles.shape[0] // 2
    err_sum, count = np.zeros(Q), np.zeros(Q)
    for cam, gt in zip(cameras, photos):
        r = render_asset(asset, cam, quads=True)
        e = ((r["rgb"] - torch.as_tensor(gt, dtype=torch.float32)) ** 2).mean(-1).numpy()  # [H, W]
        q = r["quad"].numpy()
        ss = q.shape[-1]
        e = np.repeat(e[..., None], ss, axis=-1)
        ok = q >= 0
        np.add.at(err_sum, q[ok], e[ok])
        np.add.at(count, q[ok], 1)
    return err_sum, count


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman's rank correlation (average ranks for ties)."""
    def ranks(v):
        order = np.argsort(v, kind="mergesort")
        r = np.empty(len(v))
        r[order] = np.arange(len(v))
        vs = v[order]
        # average the ranks of ties
        _, start, counts = np.unique(vs, return_index=True, return_counts=True)
        for s, c in zip(start, counts):
            if c > 1:
                r[order[s:s + c]] = s + (c - 1) / 2
        return r
    rx, ry = ranks(np.asarray(x, float)), ranks(np.asarray(y, float))
    rx, ry = rx - rx.mean(), ry - ry.mean()
    den = np.sqrt((rx ** 2).sum() * (ry ** 2).sum())
    return float((rx * ry).sum() / den) if den > 0 else float("nan")


BANDS = ((0, 1), (2, 4), (5, 9), (10, 10 ** 9))
"""View-count bands of the evidence report (the overlay's red < 2, yellow 2-4, then two more)."""


def error_by_views(views: np.ndarray, err_sum: np.ndarray, count: np.ndarray) -> list[dict]:
    """Held-out error per view-count band: ``[{"band", "quads", "samples", "mse", "psnr"}]``."""
    rows = []
    for lo, hi in BANDS:
        m = (views >= lo) & (views <= hi) & (count > 0)
        n = float(count[m].sum())
        mse = float(err_sum[m].sum() / n) if n else float("nan")
        rows.append({"band": f"{lo}-{hi}" if hi < 10 ** 9 else f"{lo}+", "quads": int(m.sum()),
                     "samples": int(n), "mse": mse,
                     "psnr": float(-10 * np.log10(mse)) if n and mse > 0 else float("nan")})
    return rows


@dataclass
class WeakRegion:
    """A cluster of baked quads few training photos saw: where to take more photos."""

    centre: list
    """``[3]`` world centre of its quads."""
    quads: int
    views: float
    """Mean training photos per quad."""
    camera: dict
    """``{"position", "look_at"}``: a viewpoint to fly to (from the direction of the training
    photos that saw it best, at the median training distance)."""
    nearest: int = -1
    """Index (in ``train_centres``) of the training camera nearest the region."""
    members: np.ndarray | None = None
    """Indices (into the evidence's quads) of the region's quads."""


def weak_regions(ev: QuadEvidence, train_centres: np.ndarray, max_views: int = 1, cell: float | None = None,
                 min_quads: int = 20, limit: int = 8, box: tuple | None = None) -> list[WeakRegion]:
    """Clusters of quads with at most ``max_views`` photos, biggest first.

    ``box``: ``(centre [3], half)``, only quads inside this cube (the manifest's ``cube``: the
    object, not a contracted scene's background shell, which no second visit will cover).
    Quads are binned on a coarse world grid (``cell``: default 1/16 of the box side, or of the
    quads' extent) and face-adjacent occupied bins are joined; clusters under ``min_quads`` quads
    are dropped. Biggest first, then the fewest views. Each region's camera is the nearest
    training camera's position, looking at the region's centre.
    """
    weak = ev.weak(max_views)
    if box is not None:
        c0, half = np.asarray(box[0], np.float64), float(box[1])
        weak &= (np.abs(ev.centres - c0) <= half).all(1)
        cell = cell or 2 * half / 16
    if not weak.any():
        return []
    pts = ev.centres[weak]
    lo, hi = ev.centres.min(0), ev.centres.max(0)
    size = float(cell or max(float((hi - lo).max()) / 16, 1e-9))
    keys = np.floor((pts - lo) / size).astype(np.int64)
    uniq, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    index = {tuple(k): i for i, k in enumerate(uniq)}
    parent = list(range(len(uniq)))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i
    for i, k in enumerate(uniq):
        for ax in range(3):
            nb = list(k)
            nb[ax] += 1
            j = index.get(tuple(nb))
            if j is not None:
                parent[find(i)] = find(j)
    roots = np.array([find(i) for i in range(len(uniq))])[inv]
    out = []
    views_weak = ev.views[weak]
    index_weak = np.flatnonzero(weak)
    for r in np.unique(roots):
        m = roots == r
        if m.sum() < min_quads:
            continue
        c = pts[m].mean(0)
        d = np.linalg.norm(train_centres - c, axis=1)
        k = int(np.argmin(d))
        near = train_centres[k]
        out.append(WeakRegion([float(x) for x in c], int(m.sum()), float(views_weak[m].mean()),
                              {"position": [float(x) for x in near], "look_at": [float(x) for x in c]},
                              nearest=k, members=index_weak[m]))
    out.sort(key=lambda w: (-w.quads, w.views))  # the biggest first, then the least seen
    return out[:limit]
