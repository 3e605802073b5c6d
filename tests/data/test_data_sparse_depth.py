"""Sparse depth samples in transforms.json scenes: rasterised at any downscale into depths + weights."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from PIL import Image

from heritage_nerf.data import SceneError, load_scene
from heritage_nerf.data.sparse_depth import rasterize

#         u      v    depth weight
SAMPLES = [
    (0.5, 0.5, 2.0, 0.9),  # ds1 (0, 0); ds2 (0, 0)
    (1.9, 0.2, 3.0, 0.5),  # ds1 (1, 0); ds2 (0, 0): loses to the heavier sample above
    (3.0, 4.0, 1.5, 0.4),  # ds1 (3, 4); ds2 (1, 2)
    (7.99, 5.5, 4.0, 0.7),  # ds1 (7, 5); ds2 (3, 2)
    (6.2, 1.1, 5.0, 0.3),  # ds1 (6, 1); ds2 (3, 0): ties with the next on weight at ds2 ...
    (7.0, 0.0, 2.5, 0.3),  # ds1 (7, 0); ds2 (3, 0): ... and is farther, so this one is kept
    (5.0, 5.0, 0.0, 0.8),  # depth 0: invalid, dropped
    (8.0, 1.0, 1.0, 0.8),  # u = w: outside the image, dropped
]


def _write(root, j, samples=SAMPLES):
    arr = np.array(samples, np.float64)
    np.savez(root / f"sd{j}.npz", uv=arr[:, :2].astype(np.float32), depth=arr[:, 2].astype(np.float32),
             weight=arr[:, 3].astype(np.float32))
    return {"sparse_depth_path": f"sd{j}.npz"}


def _expected(ds):
    h, w = 6 // ds, 8 // ds
    d, wt = torch.zeros(h, w), torch.zeros(h, w)
    cells = ({(0, 0): (2.0, 0.9), (0, 1): (3.0, 0.5), (4, 3): (1.5, 0.4), (5, 7): (4.0, 0.7), (1, 6): (5.0, 0.3),
              (0, 7): (2.5, 0.3)} if ds == 1 else
             {(0, 0): (2.0, 0.9), (2, 1): (1.5, 0.4), (2, 3): (4.0, 0.7), (0, 3): (2.5, 0.3)})
    for (r, c), (dv, wv) in cells.items():
        d[r, c], wt[r, c] = dv, wv
    return d, wt


@pytest.mark.parametrize("ds", [1, 2])
def test_samples_land_in_floor_u_over_downscale(ring_scene, ds):
    # frame 0 has samples, the others none: all zeros there (no depth, weight 0)
    path = ring_scene(per_frame=lambda i, root: _write(root, i) if i == 0 else {},
                      extra_top={"depth_scale": 7.0})  # ignored: sparse depth is in world units
    s = load_scene(path, split="all", downscale=ds)
    d, wt = _expected(ds)
    assert s.depths.shape == s.depth_weights.shape == (9, 6 // ds, 8 // ds)
    torch.testing.assert_close(s.depths[0], d)
    torch.testing.assert_close(s.depth_weights[0], wt)
    assert not s.depths[1:].any() and not s.depth_weights[1:].any()
    assert s.meta["sparse_depth_pixels"] == len(_expected(ds)[0].nonzero())
    sub = s.subset([0, 2])
    torch.testing.assert_close(sub.depth_weights[0], wt)


def test_rasterize_drops_samples_in_the_cropped_border():
    # a 7 x 9 image at downscale 2 is 3 x 4: row 6 and column 8 are cropped
    uv = np.array([[8.5, 1.0], [1.0, 6.5], [7.9, 5.9]])
    d, w = rasterize(uv, np.array([1.0, 2.0, 3.0]), np.array([1.0, 1.0, 0.5]), 2, (3, 4))
    assert d.shape == (3, 4) and int((d > 0).sum()) == 1 and float(d[2, 3]) == 3.0 and float(w[2, 3]) == 0.5


def test_dense_depth_wins_and_sparse_fills_its_holes(ring_scene):
    def both(i, root):
        depth = np.full((6, 8), 1000, np.uint16)
        depth[:, 4:] = 0  # right half invalid
        Image.fromarray(depth).save(root / f"d{i}.png")
        return {"depth_file_path": f"d{i}.png", **_write(root, i)}

    s = load_scene(ring_scene(per_frame=both), split="all")
    d, w = s.depths[0], s.depth_weights[0]
    assert torch.equal(d[:, :4], torch.ones(6, 4)) and torch.equal(w[:, :4], torch.ones(6, 4))
    # right half: only the samples at (5, 7), (1, 6), (0, 7)
    assert float(d[5, 7]) == 4.0 and float(w[5, 7]) == pytest.approx(0.7)
    assert float(d[0, 7]) == 2.5 and int((d[:, 4:] > 0).sum()) == 3


def test_weights_follow_depths_without_sparse_samples(ring_scene):
    assert load_scene(ring_scene(), split="all").depth_weights is None

    def dense(i, root):
        depth = np.full((6, 8), 500, np.uint16)
        depth[0, 0] = 0
        Image.fromarray(depth).save(root / f"d{i}.png")
        return {"depth_file_path": f"d{i}.png"}

    s = load_scene(ring_scene(per_frame=dense), split="all")
    assert torch.equal(s.depth_weights, (s.depths > 0).float())


def test_bad_sparse_depth_files_name_themselves(ring_scene):
    path = ring_scene(per_frame=lambda i, root: {"sparse_depth_path": f"sd{i}.npz"})
    with pytest.raises(SceneError, match=r"sparse depth file not found: .*sd0\.npz"):
        load_scene(path, split="all")
    data = json.loads(path.read_text())
    for j in range(9):
        (path.parent / f"sd{j}.npz").write_bytes(b"not a zip")
    with pytest.raises(SceneError, match=r"cannot read sparse depth .*sd0\.npz"):
        load_scene(path, split="all")
    for j in range(9):
        np.savez(path.parent / f"sd{j}.npz", uv=np.zeros((3, 2)))
    with pytest.raises(SceneError, match=r"sd0\.npz: sparse depth needs arrays uv, depth; missing depth"):
        load_scene(path, split="all")
    for j in range(9):
        np.savez(path.parent / f"sd{j}.npz", uv=np.zeros((3, 2)), depth=np.ones(4))
    with pytest.raises(SceneError, match=r"expected uv \[M, 2\], depth \[M\]"):
        load_scene(path, split="all")
    assert data["frames"][0]["sparse_depth_path"] == "sd0.npz"


def test_numpy_reads_on_the_loader_pool_take_the_header_lock(tmp_path):
    """CPython 3.11's AST builder is not safe from two threads at once and numpy parses .npy
    headers with it (a CI run failed so): sparse and .npy depth reads wait for the shared lock."""
    import threading

    from heritage_nerf.data.images import NUMPY_READ_LOCK, read_depth
    from heritage_nerf.data.sparse_depth import read_sparse_depth

    npz = tmp_path / "s.npz"
    np.savez(npz, uv=np.array([[1.0, 2.0]], np.float32), depth=np.array([3.0], np.float32))
    npy = tmp_path / "d.npy"
    np.save(npy, np.full((4, 6), 2.0, np.float32))
    got = {}
    readers = [threading.Thread(target=lambda: got.__setitem__("sparse", read_sparse_depth(npz))),
               threading.Thread(target=lambda: got.__setitem__("dense", read_depth(npy)))]
    with NUMPY_READ_LOCK:
        for t in readers:
            t.start()
        for t in readers:
            t.join(0.3)
        assert not got and all(t.is_alive() for t in readers)  # both wait for the lock
    for t in readers:
        t.join(10)
    assert got["sparse"][1].tolist() == [3.0] and got["dense"].shape == (4, 6)
