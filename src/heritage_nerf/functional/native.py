"""Compiled fast paths (``csrc/*.c``), loaded with ctypes: the ray / feature-mesh search
(``trace.c``) and row gather / scatter-add for the big parameter tables (``rows.c``).

The C files are compiled once with the system C compiler (about a second) into the user cache
(``$HNERF_CACHE`` or ``~/.cache/heritage_nerf``), keyed by a hash of its source, so editing it
rebuilds it. Where no compiler is available, :func:`available` is False and callers use the
plain-torch reference in :mod:`heritage_nerf.functional.quads` (same results, slower); the test
``tests/functional/test_quads.py`` checks that the two agree.

``python -m heritage_nerf.functional.native build`` compiles it ahead of time (``make install``).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import torch

_SRCS = [Path(__file__).with_name("csrc") / name for name in ("trace.c", "rows.c", "trilerp.c", "hits.c", "multires.c")]
_HEADERS = [Path(__file__).with_name("csrc") / "field.h"]  # part of the cache key, not compiled alone
_lock = threading.Lock()
_lib: ctypes.CDLL | None = None
_error: str | None = None


def cache_dir() -> Path:
    return Path(os.environ.get("HNERF_CACHE", Path.home() / ".cache" / "heritage_nerf"))


def _library_path() -> Path:
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in _SRCS + _HEADERS)).hexdigest()[:16]
    return cache_dir() / "native" / f"hnerf-{digest}.so"


def build(verbose: bool = False) -> Path:
    """Compile the C sources if needed and return the shared library's path (atomic write)."""
    out = _library_path()
    if out.exists():
        return out
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise RuntimeError("no C compiler found (install gcc) -- falling back to plain torch")
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=out.parent)
    os.close(fd)
    cmd = [cc, "-O3", "-fopenmp", "-shared", "-fPIC", *map(str, _SRCS), "-o", tmp, "-lm"]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:  # retry without OpenMP (e.g. a compiler without libgomp)
            cmd = [c for c in cmd if c != "-fopenmp"]
            res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"compiling {[p.name for p in _SRCS]} failed:\n{res.stderr}")
        if verbose and res.stderr:
            print(res.stderr, file=sys.stderr)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out


def _load() -> ctypes.CDLL | None:
    global _lib, _error
    with _lock:
        if _lib is not None or _error is not None:
            return _lib
        if os.environ.get("HNERF_NO_NATIVE"):
            _error = "disabled by HNERF_NO_NATIVE"
            return None
        try:
            lib = ctypes.CDLL(str(build()))
        except (OSError, RuntimeError) as e:
            _error = str(e)
            return None
        p = ctypes.c_void_p
        lib.hnerf_trace.restype = ctypes.c_int
        lib.hnerf_trace.argtypes = [ctypes.c_int, p, p, p, p, ctypes.c_int, p, ctypes.c_float, p, p,
                                    ctypes.c_int, ctypes.c_int, p, p, p, p, p, p, ctypes.c_int, p, p]
        lib.hnerf_gather_rows.restype = ctypes.c_int64
        lib.hnerf_gather_rows.argtypes = [ctypes.c_int64, ctypes.c_int, p, ctypes.c_int64, p, p]
        lib.hnerf_scatter_add_rows.restype = None
        lib.hnerf_scatter_add_rows.argtypes = [ctypes.c_int64, ctypes.c_int, p, p, p, p]
        i64, i32, f32 = ctypes.c_int64, ctypes.c_int, ctypes.c_float
        lib.hnerf_hits_fwd.restype = i64
        lib.hnerf_hits_fwd.argtypes = [i64, i32, p, f32, p, p, p, p, p, p, p, p]
        lib.hnerf_hits_bwd.restype = None
        lib.hnerf_hits_bwd.argtypes = [i64, i32, p, f32, p, p, p, p, p, p, p, p, p, p, p]
        lib.hnerf_hits_bwd_rays.restype = None
        lib.hnerf_hits_bwd_rays.argtypes = [i64, i32, p, f32, p, p, p, p, p, p, p, p, p]
        lib.hnerf_row_adam.restype = i64
        lib.hnerf_row_adam.argtypes = [i64, i32, p, p, p, p, p, f32, f32, f32, f32, f32, f32, i32]
        lib.hnerf_trilerp_fwd.restype = i64
        lib.hnerf_trilerp_fwd.argtypes = [i64, i32, p, i64, i32, i32, p, p, p]
        lib.hnerf_transmit_fwd.restype = None
        lib.hnerf_transmit_fwd.argtypes = [i64, p, p, p, p, p]
        lib.hnerf_transmit_bwd.restype = None
        lib.hnerf_transmit_bwd.argtypes = [i64, p, p, p, p, p, p, p]
        lib.hnerf_pack_hits.restype = None
        lib.hnerf_pack_hits.argtypes = [i64, i64, p, p, p, p, p, p, p, p]
        lib.hnerf_corner_cells.restype = i64
        lib.hnerf_corner_cells.argtypes = [i64, i32, p, i32, p]
        lib.hnerf_multires_fwd.restype = None
        lib.hnerf_multires_fwd.argtypes = [i64, i32, i32, p, p, p, p, p, p, p]
        lib.hnerf_multires_bwd.restype = None
        lib.hnerf_multires_bwd.argtypes = [i64, i32, i32, p, p, p, p, p, p, p, p]
        lib.hnerf_multires_bwd_points.restype = None
        lib.hnerf_multires_bwd_points.argtypes = [i64, i32, i32, p, p, p, p, p, p, p, p]
        lib.hnerf_trilerp_bwd.restype = None
        lib.hnerf_trilerp_bwd.argtypes = [i64, i32, p, i64, i32, i32, p, p, p, p, p, p]
        _lib = lib
        return lib


def available() -> bool:
    """True when the compiled tracer can be used."""
    return _load() is not None


def unavailable_reason() -> str | None:
    _load()
    return _error


def _ptr(t: torch.Tensor) -> int:
    return t.data_ptr()


class _Stop(ctypes.Structure):
    """``hnerf_stop_t`` of csrc/field.h (same field order and types)."""

    _fields_ = [("table", ctypes.c_void_p), ("T", ctypes.c_int64), ("F", ctypes.c_int32),
                ("hashed", ctypes.c_int32), ("w1", ctypes.c_void_p), ("b1", ctypes.c_void_p),
                ("w2", ctypes.c_void_p), ("b2", ctypes.c_float), ("H", ctypes.c_int32),
                ("texel_m", ctypes.c_int32), ("stop_T", ctypes.c_float), ("opaque", ctypes.c_float),
                ("n_opaque", ctypes.c_int32), ("min_alpha", ctypes.c_float)]


MAX_FIELD_DIM, MAX_HIDDEN = 64, 256  # csrc/field.h: HNERF_MAX_F, HNERF_MAX_H


def _stop_struct(rule, res: int):
    """``(struct, tensors kept alive)`` for a :class:`heritage_nerf.functional.early_stop.StopRule`."""
    f = rule.field
    keep = [x.detach().to(torch.float32).contiguous() for x in (f.table, f.w1, f.b1, f.w2)]
    table, w1, b1, w2 = keep
    if table.shape[1] > MAX_FIELD_DIM or w1.shape[0] > MAX_HIDDEN:
        raise ValueError(f"opacity field too wide for the tracer (F {table.shape[1]}, H {w1.shape[0]})")
    st = _Stop(table.data_ptr(), table.shape[0], table.shape[1], int((res + 1) ** 3 > table.shape[0]),
               w1.data_ptr(), b1.data_ptr(), w2.data_ptr(), float(f.b2.detach().reshape(-1)[0]), w1.shape[0],
               max(0, f.patch - 1), float(rule.stop_T), float(rule.opaque), int(rule.n_opaque),
               float(rule.min_alpha))
    return st, keep


def trace(origins: torch.Tensor, dirs: torch.Tensor, t_near: torch.Tensor, t_far: torch.Tensor,
          offsets: torch.Tensor, limit: float, occupancy: torch.Tensor, res: int, cap: int,
          macro: torch.Tensor | None = None, block: int = 0, stop=None, group_start: torch.Tensor | None = None,
          quad_mask: torch.Tensor | None = None, curved: torch.Tensor | None = None):
    """Find every ray / quad-triangle intersection in occupied cells, in depth order.

    Args:
        origins, dirs: ``[R, 3]`` float32 ray origins and directions **in grid units**
            (any direction length; ``t`` is in the same parametrisation).
        t_near, t_far: ``[R]`` float32 segment of each ray inside the grid.
        offsets: ``[res**3, 3]`` float32 vertex offsets in grid units; the vertex of a cell is
            its centre plus the offset clamped to ``(-limit, limit)``.
        occupancy: ``[res**3]`` bool / uint8, cells to search.
        macro, block: optional ``[M^3]`` uint8 occupancy of ``block^3`` blocks of cells
            (``M = ceil(res / block)``): a block marked 0 must hold no occupied cell.
        res: grid resolution N.
        cap: maximum hits kept per ray.
        stop: optional :class:`heritage_nerf.functional.early_stop.StopRule`: each ray ends at the
            hit after which it is settled (early ray termination; see that module).
        group_start: with ``stop``, ``[G + 1]`` int32: segments ``group_start[g] ..
            group_start[g+1] - 1`` are the consecutive parts of one ray (None: one ray each).
        quad_mask: optional ``[3 res**3]`` bool by quad id: quads marked False are never hit.
        curved: optional ``[res**3]`` bool, cells where the renderer recomputes hits on world
            triangles: with ``stop``, a hit there is dropped only below 0.01 and an opaque one
            counts half towards the binary stop (:func:`early_stop.keep_prefix`).

    Returns:
        ``(qt [R, K] int32, cell [R, K] int32, t [R, K] float32, count [R] int32, overflowed)``
        with ``K = min(cap, max count)``; entries past ``count[r]`` are undefined.
        ``qt = 2 * quad_id + triangle``; ``overflowed`` is the number of rays cut at ``cap``.
    """
    lib = _load()
    if lib is None:
        raise RuntimeError(f"native tracer unavailable: {_error}")
    R = origins.shape[0]
    o = origins.detach().to(torch.float32).contiguous()
    d = dirs.detach().to(torch.float32).contiguous()
    tn = t_near.detach().to(torch.float32).contiguous()
    tf = t_far.detach().to(torch.float32).contiguous()
    v = offsets.detach().to(torch.float32).contiguous()
    occ = occupancy.detach().to(torch.uint8).contiguous()
    qt = torch.empty(R, cap, dtype=torch.int32)
    cell = torch.empty(R, cap, dtype=torch.int32)
    t = torch.empty(R, cap, dtype=torch.float32)
    count = torch.empty(R, dtype=torch.int32)
    mac = None if macro is None or block <= 0 else macro.detach().to(torch.uint8).contiguous()
    st, alive = (None, None) if stop is None else _stop_struct(stop, res)
    gs = None if stop is None or group_start is None else group_start.to(torch.int32).contiguous()
    qm = None if quad_mask is None or quad_mask.numel() == 0 else quad_mask.detach().to(torch.uint8).contiguous()
    if qm is not None and qm.shape[0] != 3 * res ** 3:
        raise ValueError(f"quad_mask has {qm.shape[0]} entries, expected 3 * {res}^3")
    cv = None if curved is None or curved.numel() == 0 else curved.detach().to(torch.uint8).contiguous()
    if cv is not None and cv.shape[0] != res ** 3:
        raise ValueError(f"curved has {cv.shape[0]} entries, expected {res}^3")
    over = lib.hnerf_trace(R, _ptr(o), _ptr(d), _ptr(tn), _ptr(tf), res, _ptr(v), limit, _ptr(occ),
                           None if mac is None else _ptr(mac), block if mac is not None else 0, cap,
                           _ptr(qt), _ptr(cell), _ptr(t), _ptr(count),
                           None if st is None else ctypes.addressof(st), None if gs is None else _ptr(gs),
                           0 if gs is None else gs.shape[0] - 1, None if qm is None else _ptr(qm),
                           None if cv is None else _ptr(cv))
    del alive
    k = int(count.max()) if R else 0
    return qt[:, :k], cell[:, :k], t[:, :k], count, int(over)


def transmit_forward(alpha: torch.Tensor, start: torch.Tensor, count: torch.Tensor):
    """Packed exclusive transmittance (csrc/rows.c): ``(T [M], T_final [R])``."""
    lib = _load()
    a = alpha.detach().to(torch.float32).contiguous()
    T = torch.empty_like(a)
    Tf = torch.empty(start.shape[0], dtype=torch.float32)
    lib.hnerf_transmit_fwd(start.shape[0], _ptr(start), _ptr(count), _ptr(a), _ptr(T), _ptr(Tf))
    return T, Tf


def transmit_backward(alpha, start, count, T, gT, gTf) -> torch.Tensor:
    """Gradient ``[M]`` of :func:`transmit_forward` wrt ``alpha`` (``gT``, ``gTf`` may be None)."""
    lib = _load()
    gT = None if gT is None else gT.to(torch.float32).contiguous()
    gTf = None if gTf is None else gTf.to(torch.float32).contiguous()
    ga = torch.empty_like(T)
    lib.hnerf_transmit_bwd(start.shape[0], _ptr(start), _ptr(count), _ptr(alpha), _ptr(T),
                           None if gT is None else _ptr(gT), None if gTf is None else _ptr(gTf), _ptr(ga))
    return ga


def pack_hits(qt: torch.Tensor, cell: torch.Tensor, count: torch.Tensor):
    """Rows of :func:`trace` -> flat hits: ``(qt [M], cell [M], row [M], pos [M])`` int64, row
    by row in depth order (``M = count.sum()``)."""
    lib = _load()
    S = qt.shape[0]
    if qt.stride(1) != 1 or cell.stride() != qt.stride():
        qt, cell = qt.contiguous(), cell.contiguous()
    K = qt.stride(0) if S else 0  # row stride: trace's rows are views of wider buffers
    count = count.to(torch.int32).contiguous()
    start = (torch.cumsum(count, 0, dtype=torch.int64) - count).contiguous()
    M = int(count.sum())
    outs = [torch.empty(M, dtype=torch.int64) for _ in range(4)]
    lib.hnerf_pack_hits(S, K, _ptr(count), _ptr(start), _ptr(qt), _ptr(cell), *map(_ptr, outs))
    return tuple(outs)


def gather_rows(table: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``table [T, C]`` float32 contiguous, ``idx [M]`` int64 -> ``[M, C]`` rows (no autograd)."""
    lib = _load()
    idx = idx.contiguous()
    out = torch.empty(idx.shape[0], table.shape[1], dtype=torch.float32)
    bad = lib.hnerf_gather_rows(idx.shape[0], table.shape[1], _ptr(table), table.shape[0], _ptr(idx), _ptr(out))
    _refuse(bad, idx.shape[0], f"row indices outside a table of {table.shape[0]} rows")
    return out


def _refuse(bad: int, total: int, what: str) -> None:
    """The kernels check their indices (an index beyond a table would read foreign memory, a
    different answer on every run) and report how many were bad; refuse the whole call."""
    if bad:
        raise IndexError(f"{bad} of {total} {what}")


def corner_cells(ids: torch.Tensor, res: int, triangles: bool) -> torch.Tensor:
    """Flat corner cells of quads (``ids`` quad ids -> ``[M, 4]`` V00, V10, V11, V01) or of
    triangles (``ids`` hit codes ``2 * quad + tri`` -> ``[M, 3]``); see functional/quads.
    Raises IndexError for ids that are no quad of the grid."""
    lib = _load()
    ids = ids.to(torch.int64).contiguous()
    out = torch.empty(ids.shape[0], 3 if triangles else 4, dtype=torch.int64)
    bad = lib.hnerf_corner_cells(ids.shape[0], res, _ptr(ids), int(triangles), _ptr(out))
    _refuse(bad, ids.shape[0], f"ids that are no quad of a {res}^3 grid")
    return out


def scatter_add_rows(g: torch.Tensor, idx: torch.Tensor, grad: torch.Tensor, touched: torch.Tensor) -> None:
    """``grad[idx[m]] += g[m]`` and ``touched[idx[m]] = 1`` in place (``grad [T, C]`` float32,
    ``touched [T]`` uint8, both contiguous)."""
    lib = _load()
    g = g.to(torch.float32).contiguous()
    idx = idx.contiguous()
    lib.hnerf_scatter_add_rows(idx.shape[0], g.shape[1], _ptr(g), _ptr(idx), _ptr(grad), _ptr(touched))


def hits_forward(offsets, limit, qt, cell, ray, og, dg, res):
    """Fused exact hit geometry (see csrc/hits.c): ``(t [M], b [M, 2], frac [M, 3])``."""
    lib = _load()
    M = qt.shape[0]
    t = torch.empty(M, dtype=torch.float32)
    b = torch.empty(M, 2, dtype=torch.float32)
    frac = torch.empty(M, 3, dtype=torch.float32)
    bad = lib.hnerf_hits_fwd(M, res, _ptr(offsets), limit, _ptr(qt), _ptr(cell), _ptr(ray), _ptr(og), _ptr(dg),
                             _ptr(t), _ptr(b), _ptr(frac))
    _refuse(bad, M, f"hits whose quad or cell is outside the {res}^3 grid")
    return t, b, frac


def hits_backward(offsets, limit, qt, cell, ray, og, dg, res, t, b, g_t, g_frac, grad, touched) -> None:
    """Accumulate the offsets' gradient of :func:`hits_forward` into ``grad`` / ``touched``."""
    lib = _load()
    g_t = None if g_t is None else g_t.to(torch.float32).contiguous()
    g_frac = None if g_frac is None else g_frac.to(torch.float32).contiguous()
    lib.hnerf_hits_bwd(qt.shape[0], res, _ptr(offsets), limit, _ptr(qt), _ptr(cell), _ptr(ray), _ptr(og),
                       _ptr(dg), _ptr(t), _ptr(b), None if g_t is None else _ptr(g_t),
                       None if g_frac is None else _ptr(g_frac), _ptr(grad), _ptr(touched))


def hits_backward_rays(offsets, limit, qt, cell, ray, og, dg, res, t, g_t, g_frac) -> torch.Tensor:
    """``[M, 3]`` gradient of :func:`hits_forward`'s outputs with respect to each hit's ray
    origin (its direction's is ``t`` times it; csrc/hits.c). The caller sums the rows of a ray."""
    lib = _load()
    g_t = None if g_t is None else g_t.to(torch.float32).contiguous()
    g_frac = None if g_frac is None else g_frac.to(torch.float32).contiguous()
    g_o = torch.empty(qt.shape[0], 3, dtype=torch.float32)
    lib.hnerf_hits_bwd_rays(qt.shape[0], res, _ptr(offsets), limit, _ptr(qt), _ptr(cell), _ptr(ray), _ptr(og),
                            _ptr(dg), _ptr(t), None if g_t is None else _ptr(g_t),
                            None if g_frac is None else _ptr(g_frac), _ptr(g_o))
    return g_o


def row_adam(param, grad, m, v, touched, lr, b1, b2, bc1, bc2, eps, update=True) -> int:
    """In-place lazy Adam on the rows marked in ``touched`` (then cleared, with their grad).
    All tensors float32 contiguous ``[T, C]`` (``touched``: uint8 ``[T]``)."""
    lib = _load()
    return int(lib.hnerf_row_adam(param.shape[0], param.shape[1], _ptr(param), _ptr(grad), _ptr(m),
                                  _ptr(v), _ptr(touched), lr, b1, b2, bc1, bc2, eps, int(update)))


def trilerp_forward(table: torch.Tensor, cell: torch.Tensor, frac: torch.Tensor, res: int,
                    hashed: bool) -> torch.Tensor:
    """Fused :func:`heritage_nerf.functional.hashgrid.interpolate` (``[M, F]``, no autograd)."""
    lib = _load()
    M, F = cell.shape[0], table.shape[1]
    out = torch.empty(M, F, dtype=torch.float32)
    bad = lib.hnerf_trilerp_fwd(M, F, _ptr(table), table.shape[0], res, int(hashed), _ptr(cell), _ptr(frac),
                                _ptr(out))
    _refuse(bad, M, f"points whose cell is outside the {res}^3 grid")
    return out


def trilerp_backward(table, cell, frac, res: int, hashed: bool, gout, gtable=None, touched=None,
                     want_frac: bool = True):
    """Backward of :func:`trilerp_forward`: accumulates ``w * gout`` into ``gtable`` (marking
    ``touched``) when given, and returns ``d<out, gout>/d frac`` ``[M, 3]`` (or None)."""
    lib = _load()
    M, F = cell.shape[0], table.shape[1]
    gout = gout.to(torch.float32).contiguous()
    gfrac = torch.empty(M, 3, dtype=torch.float32) if want_frac else None
    lib.hnerf_trilerp_bwd(M, F, _ptr(table), table.shape[0], res, int(hashed), _ptr(cell), _ptr(frac),
                          _ptr(gout), _ptr(gtable) if gtable is not None else None,
                          _ptr(touched) if touched is not None else None,
                          _ptr(gfrac) if gfrac is not None else None)
    return gfrac


def _levels_arrays(lv):
    """The per-level arrays csrc/multires.c reads (res, off, size, direct), cached on the layout."""
    key = ("_native", lv)
    got = _LEVELS_CACHE.get(key)
    if got is None:
        L = len(lv.res)
        got = (torch.tensor(lv.res, dtype=torch.int32), torch.tensor(lv.off, dtype=torch.int64),
               torch.tensor(lv.size, dtype=torch.int64),
               torch.tensor([int(lv.direct(i)) for i in range(L)], dtype=torch.int32))
        _LEVELS_CACHE[key] = got
    return got


_LEVELS_CACHE: dict = {}


def multires_forward(table: torch.Tensor, points: torch.Tensor, lv) -> torch.Tensor:
    """``[M, L F]`` multi-resolution encoding of ``points [M, 3]`` (csrc/multires.c)."""
    lib = _load()
    if table.shape[0] != lv.rows or table.shape[1] != lv.features:
        raise ValueError(f"table {tuple(table.shape)} does not match the levels ({lv.rows}, {lv.features})")
    res, off, size, direct = _levels_arrays(lv)
    M, L = points.shape[0], len(lv.res)
    out = torch.empty(M, L * lv.features, dtype=torch.float32)
    lib.hnerf_multires_fwd(M, L, lv.features, _ptr(table), _ptr(res), _ptr(off), _ptr(size), _ptr(direct),
                           _ptr(points), _ptr(out))
    return out


def multires_backward(points: torch.Tensor, lv, gout: torch.Tensor, gtable: torch.Tensor,
                      touched: torch.Tensor) -> None:
    """``gtable[rows] += w * gout`` for :func:`multires_forward`, marking ``touched`` rows."""
    lib = _load()
    res, off, size, direct = _levels_arrays(lv)
    g = gout.detach().to(torch.float32).contiguous()
    lib.hnerf_multires_bwd(points.shape[0], len(lv.res), lv.features, _ptr(res), _ptr(off), _ptr(size),
                           _ptr(direct), _ptr(points), _ptr(g), _ptr(gtable), _ptr(touched))


def multires_backward_points(table: torch.Tensor, points: torch.Tensor, lv, gout: torch.Tensor) -> torch.Tensor:
    """``[M, 3]`` gradient of ``<multires_forward(table, points), gout>`` with respect to the
    points (zero on an axis where a point lies outside ``[0, 1]``)."""
    lib = _load()
    res, off, size, direct = _levels_arrays(lv)
    g = gout.detach().to(torch.float32).contiguous()
    out = torch.empty(points.shape[0], 3, dtype=torch.float32)
    lib.hnerf_multires_bwd_points(points.shape[0], len(lv.res), lv.features, _ptr(table), _ptr(res), _ptr(off),
                                  _ptr(size), _ptr(direct), _ptr(points), _ptr(g), _ptr(out))
    return out


def _main(argv: list[str]) -> int:
    if argv[:1] == ["build"]:
        try:
            print(f"native kernels: {build(verbose=True)}")
        except RuntimeError as e:
            print(f"native kernels not built ({e}); the plain-torch path will be used", file=sys.stderr)
        return 0
    print("usage: python -m heritage_nerf.functional.native build", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
