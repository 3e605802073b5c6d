"""Scene spaces: the one warp between world space and the quad grid, for every kind of scene.

A feature mesh lives in *grid space*: cells ``[i, i+1] x [j, j+1] x [k, k+1]`` of a ``G^3`` grid,
where quads are flat and rays are traced exactly (functional/quads). A scene space says where
that grid sits in the world:

- :class:`BoxSpace` (``"box"``): an affine cube around an object; rays that leave it see the
  background. Synthetic objects, objects on a turntable with masks.
- :class:`ContractedSpace` (``"contract"``): the object box keeps the full ``N^3`` resolution
  and an outer shell of ``M`` cells per side holds everything else out to ``far`` box radii, in
  the contracted coordinate ``z = y / r * (1 + (1 - 1/r) / (1 - 1/far))`` (``y`` the
  box-normalised point, ``r = |y|_inf > 1``; mip-NeRF 360's contraction with the max-norm, so
  cube shells stay cube shells, and equal steps in ``z`` are equal steps in disparity). Objects in
  their surroundings (``"unbounded"``) and rooms (``"room"``: the box fitted to the room).
- :class:`NDCSpace` (``"ndc"``): normalised device coordinates of a reference camera for
  forward-facing captures (LLFF): depth out to far is covered, in equal steps of disparity.

Straight world rays stay straight in box and NDC space (affine / projective maps), so one grid
segment per ray is exact. In the contracted shell a ray is a curve: :meth:`segments` splits it
into chords between contracted sample points, each traced as a straight grid segment (about one
shell cell long, so the chord stays within a small fraction of a cell of the curve). Baked
vertices are always mapped back to world space (:meth:`to_world`), so the viewer renders plain
world-space triangles for every kind.

Every space is saved as a JSON-able dict (:meth:`to_dict`, :func:`space_from_dict`) in the run
config, the checkpoint and the asset manifest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from heritage_nerf.functional.rays import ray_box


@dataclass
class Segments:
    """Grid-space segments of world rays (several per ray where the warp bends rays).

    ``og, dg [S, 3]`` grid-unit origin and direction of each segment, searched for ``t`` in
    ``[tn, tf]`` (``[S]``); ``ray [S]`` the world ray each belongs to. Segments of one ray are
    consecutive and in depth order, so their hits concatenated are depth-sorted.
    """

    og: torch.Tensor
    dg: torch.Tensor
    tn: torch.Tensor
    tf: torch.Tensor
    ray: torch.Tensor


class SceneSpace:
    """Interface of a world <-> grid warp (see the module docstring)."""

    kind = ""
    bounded = False
    """True when the grid is all there is (rays leaving it see the background): baking then
    adds views from all around, since the back of an object must not be cut away."""
    res: int
    """Cells per axis of the whole grid, ``G``."""
    centre: torch.Tensor
    half: float

    def to_grid(self, x: torch.Tensor) -> torch.Tensor:
        """World points ``[..., 3]`` -> grid points ``[..., 3]``."""
        raise NotImplementedError

    def to_world(self, u: torch.Tensor) -> torch.Tensor:
        """Grid points ``[..., 3]`` -> world points ``[..., 3]`` (inverse of :meth:`to_grid`)."""
        raise NotImplementedError

    def segments(self, origins: torch.Tensor, dirs: torch.Tensor, near: float = 0.0) -> Segments:
        """World rays ``[R, 3]`` (unit ``dirs``) -> grid segments covering the modelled part."""
        raise NotImplementedError

    def hit_distance(self, seg: Segments, idx: torch.Tensor, t: torch.Tensor, origins: torch.Tensor,
                     dirs: torch.Tensor) -> torch.Tensor:
        """World distance along its ray of the hit at segment parameter ``t [M]`` of segments
        ``idx [M]`` (differentiable in ``t``)."""
        x = self.to_world(seg.og.index_select(0, idx) + t[:, None] * seg.dg.index_select(0, idx))
        r = seg.ray.index_select(0, idx)
        return ((x - origins.index_select(0, r)) * dirs.index_select(0, r)).sum(-1)

    def object_entry(self, origins: torch.Tensor, dirs: torch.Tensor) -> torch.Tensor:
        """``[R]`` world distance at which each ray ``[R, 3]`` reaches the object region (what the
        photos are of); ``inf`` where it misses it. The stretch before it is free space for a
        camera whose ray reached the object (training/carve.free_before_object). Default: 0,
        nothing is known free (the whole grid is the object region)."""
        return torch.zeros(origins.shape[0], device=origins.device)

    def curved_cells(self) -> torch.Tensor | None:
        """``[G^3]`` bool: cells where the warp is not affine, so a quad flat in grid space is not
        the flat world triangles the mesh draws (FeatureMesh intersects the world triangles
        there); None where it is affine everywhere (box: affine; NDC: projective, planes stay
        planes)."""
        return None

    def object_distance(self, x: torch.Tensor) -> torch.Tensor | None:
        """``[P]`` world distance from points ``x [P, 3]`` to the object region (0 inside), or
        None where the grid is all object region (nothing in it is known to be free)."""
        return None

    def to_dict(self) -> dict:
        raise NotImplementedError

    def quad_mask(self) -> torch.Tensor | None:
        """``[3 G^3]`` bool by quad id: the quads this space can use (None: all of them)."""
        return None

    def outer_cube(self) -> tuple[torch.Tensor, float] | None:
        """``(centre [3], half)`` of the world cube where the grid ends and rays leave it, if the
        grid is a cube that encloses its cameras (there a sky can close every ray: models/sky);
        None where rays never leave (NDC reaches infinity) or the grid is all there is."""
        return None

    def deformable(self) -> torch.Tensor | None:
        """``[G^3]`` bool: cells whose vertex may move off its centre (None: all of them)."""
        return None

    def with_resolution(self, n: int) -> "SceneSpace":
        """The same space with ``n`` cells across its object region (a uniformly coarser or
        finer grid: grid coordinates scale by ``new.res / self.res``)."""
        raise NotImplementedError

    def whole_rays(self) -> "SceneSpace":
        """The same space tracing every part of each ray a viewer's ray meets (the baker's
        check of what a mesh shows in front of the model's surface); itself where the space
        already does."""
        return self

    def to(self, device) -> "SceneSpace":
        return self


def _clip(og, dg, tn, tf, res: int):
    """Restrict ``[tn, tf]`` to the part of each segment inside the grid ``[0, res]^3``."""
    lo = torch.zeros(3, device=og.device, dtype=og.dtype)
    a, b = ray_box(og, dg, lo, torch.full_like(lo, float(res)))
    return torch.maximum(tn, a), torch.minimum(tf, b)


class BoxSpace(SceneSpace):
    """An affine cube ``centre +- half`` divided into ``res^3`` cells (``t`` = world distance)."""

    kind = "box"
    bounded = True

    def __init__(self, centre, half: float, res: int):
        self.centre = torch.as_tensor(centre, dtype=torch.float32).reshape(3).clone()
        self.half = float(half)
        self.res = int(res)
        self.scale = self.res / (2 * self.half)  # grid units per world unit

    def to(self, device):
        self.centre = self.centre.to(device)
        return self

    def to_grid(self, x):
        return (x - (self.centre - self.half).to(x)) * self.scale

    def to_world(self, u):
        return u / self.scale + (self.centre - self.half).to(u)

    def segments(self, origins, dirs, near=0.0):
        og, dg = self.to_grid(origins), dirs * self.scale
        R = origins.shape[0]
        tn = torch.full((R,), float(near), device=origins.device)
        tn, tf = _clip(og, dg, tn, torch.full_like(tn, float("inf")), self.res)
        return Segments(og, dg, tn, tf, torch.arange(R, device=origins.device))

    def hit_distance(self, seg, idx, t, origins, dirs):
        return t  # grid directions are world directions scaled: t is the world distance

    def to_dict(self):
        return {"kind": self.kind, "centre": self.centre.tolist(), "half": self.half, "res": self.res}

    def with_resolution(self, n):
        return BoxSpace(self.centre, self.half, n)


class ContractedSpace(SceneSpace):
    """A linear region at full resolution plus a contracted shell out to ``far`` of its radii.

    The linear region ``centre +- half`` is mapped to the grid by a separable, piecewise-affine
    warp: with ``margin = 0`` uniformly (``inner`` cells across it), else the object cube
    ``centre +- object_half`` gets ``inner`` cells and each side of it ``margin`` coarser cells out
    to the region's edge. World planes stay planes within each of those blocks, so quads there
    bake to exactly the triangles the model traced. Beyond the region, the contraction.

    Args:
        centre, half: the linear region ``centre +- half`` (world).
        inner: cells per axis of the object cube ``N`` (the whole region when ``margin`` is 0);
            margin: cells ``K`` per side between the object cube and the region's edge;
            shell: cells per side ``M``; ``res = N + 2K + 2M``.
        far: the grid ends at ``|y|_inf = far`` (radii of the linear region); rays beyond see the
            background.
        chords: chords per ray after the region (about one per shell cell); chords_before: chords
            from the camera to the region, 0 = that stretch is not modelled (the photographer
            stood there). Rays that miss the region start where they pass closest to its centre.
        object_half: the object cube's half-size (default ``half``): the region the photos are
            of (:meth:`object_entry`; training/carve.free_before_object).
        tubes: the shell holds only its "tubes" (:meth:`quad_mask`: quads on cube faces of
            constant radius, flat in the world) and each ray is traced there exactly: instead of
            long chords along the curved ray, a short chord across each tube plane it crosses,
            centred on the exact world crossing (the slab test of that radius's cube). The model
            then hits a tube quad where the mesh's triangle is; radial shell quads are never hit.
    """

    kind = "contract"

    def __init__(self, centre, half: float, inner: int, shell: int, far: float = 16.0,
                 chords: int | None = None, chords_before: int = 0, object_half: float | None = None,
                 margin: int = 0, tubes: bool = False):
        if far <= 1.0:
            raise ValueError("far must exceed 1 (the linear region's radius)")
        self.centre = torch.as_tensor(centre, dtype=torch.float32).reshape(3).clone()
        self.half, self.inner, self.shell, self.far = float(half), int(inner), int(shell), float(far)
        self.margin = int(margin)
        self.object_half = float(object_half) if object_half else self.half
        if self.margin > 0 and not self.object_half < self.half:
            raise ValueError("a margin needs an object cube smaller than the linear region")
        self.res = self.inner + 2 * self.margin + 2 * self.shell
        self.chords = int(chords if chords is not None else max(4, self.shell))
        self.chords_before = int(chords_before)
        self.tubes = bool(tubes)
        # breakpoints of the per-axis map from contracted z in [-2, 2] to grid u in [0, res]
        n, k, m = self.inner, self.margin, self.shell
        if k > 0:
            b = self.object_half / self.half
            self._zs = [-2.0, -1.0, -b, b, 1.0, 2.0]
            self._us = [0.0, m, m + k, m + k + n, m + 2 * k + n, 2 * m + 2 * k + n]
        else:
            self._zs = [-2.0, -1.0, 1.0, 2.0]
            self._us = [0.0, m, m + n, 2 * m + n]

    def to(self, device):
        self.centre = self.centre.to(device)
        return self

    # -- the contraction of region-normalised points y (|y|_inf <= 1 is the region) and its inverse
    def contract(self, y: torch.Tensor) -> torch.Tensor:
        r = y.abs().amax(-1, keepdim=True).clamp(min=1e-12)
        rc = r.clamp(1.0, self.far)
        z = y / r * (1 + (1 - 1 / rc) / (1 - 1 / self.far))
        return torch.where(r <= 1, y, z)

    def uncontract(self, z: torch.Tensor) -> torch.Tensor:
        rho = z.abs().amax(-1, keepdim=True).clamp(min=1e-12)
        w = (rho - 1).clamp(0.0, 1.0)
        r = 1 / (1 - w * (1 - 1 / self.far))
        return torch.where(rho <= 1, z, z / rho * r)

    # -- contracted coordinates z in [-2, 2] <-> grid u in [0, res], piecewise linear per axis
    @staticmethod
    def _piecewise(x, xs, ys):
        """Per element, the piecewise-linear map through knots ``xs -> ys`` (linear beyond the ends)."""
        out = ys[0] + (x - xs[0]) * ((ys[1] - ys[0]) / (xs[1] - xs[0]))
        for i in range(1, len(xs) - 1):
            seg = ys[i] + (x - xs[i]) * ((ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i]))
            out = torch.where(x > xs[i], seg, out)
        return out

    def _z_to_u(self, z):
        return self._piecewise(z, self._zs, self._us)

    def _u_to_z(self, u):
        return self._piecewise(u, self._us, self._zs)

    def to_grid(self, x):
        return self._z_to_u(self.contract((x - self.centre.to(x)) / self.half))

    def to_world(self, u):
        return self.uncontract(self._u_to_z(u)) * self.half + self.centre.to(u)

    def segments(self, origins, dirs, near=0.0):
        dev, R = origins.device, origins.shape[0]
        y0 = (origins - self.centre.to(origins)) / self.half
        dy = dirs / self.half  # t stays the world distance
        one = torch.ones(3, device=dev)
        t_in, t_out = ray_box(y0, dy, -one, one, near)
        t_enter, t_far = ray_box(y0, dy, -self.far * one, self.far * one, near)
        t_far = t_far.clamp(min=near)
        hits_box = t_out > t_in
        # a ray that misses the region: split where it comes closest to the centre
        t_mid = (-(y0 * dy).sum(-1) / (dy * dy).sum(-1)).clamp(min=near)
        t_mid = torch.minimum(t_mid, t_far)
        t_in = torch.where(hits_box, t_in, t_mid)
        t_out = torch.where(hits_box, t_out, t_mid)
        t_near = torch.minimum(t_enter, t_in)  # a camera outside the grid: from where the ray enters
        # shell parts: chords between samples, before the region uniform in t, after it uniform in
        # 1/t (the contraction's steps are steps in disparity)
        kb, ka = self.chords_before, self.chords
        sb = torch.linspace(0, 1, kb + 1, device=dev)
        tb = t_near[:, None] + (t_in - t_near)[:, None] * sb[None]
        # after the region: equal steps of 1 / (s + b), s the distance past t_out and b that
        # point's distance from the centre -- about equal steps of disparity seen from the centre
        sa = torch.linspace(0, 1, ka + 1, device=dev)
        b = (y0 + t_out[:, None] * dy).norm(dim=-1).clamp(min=1.0)[:, None] * self.half
        span = (t_far - t_out).clamp(min=0)[:, None]
        ta = t_out[:, None] + 1 / (1 / b + (1 / (span + b) - 1 / b) * sa[None]) - b
        ta = torch.minimum(torch.maximum(ta, t_out[:, None]), t_far[:, None])
        if self.margin > 0:
            # the linear region: exact pieces between the crossings of the object cube's planes
            # (the warp is affine between them, so each piece is a straight grid segment)
            bo = self.object_half / self.half
            cross = torch.cat([(bo - y0) / torch.where(dy.abs() > 1e-12, dy, torch.full_like(dy, 1e-12)),
                               (-bo - y0) / torch.where(dy.abs() > 1e-12, dy, torch.full_like(dy, 1e-12))], 1)
            cross = torch.minimum(torch.maximum(cross, t_in[:, None]), t_out[:, None])
            tl = torch.cat([t_in[:, None], cross.sort(1).values, t_out[:, None]], 1)  # [R, 8]
        else:
            tl = torch.stack([t_in, t_out], 1)
        if self.tubes:
            tb, ta = self._tube_crossings(y0, dy, t_in, t_out, near)
            return self._tube_segments(origins, dirs, tb, tl, ta, t_in, t_out, hits_box)
        ts = torch.cat([tb, tl, ta], 1)
        ug = self.to_grid(origins[:, None] + ts[..., None] * dirs[:, None])
        nb, nl = kb + 1, tl.shape[1]
        parts_t = [tb, tl, ta]
        parts_u = [ug[:, :nb], ug[:, nb:nb + nl], ug[:, nb + nl:]]
        og = torch.cat([u[:, :-1] for u in parts_u], 1)
        dg = torch.cat([u[:, 1:] - u[:, :-1] for u in parts_u], 1)
        seg_len = torch.cat([t[:, 1:] - t[:, :-1] for t in parts_t], 1)
        P = og.shape[1]
        tn = torch.zeros(R, P, device=dev)
        tf = (seg_len > 0).float()
        if self.margin == 0:
            # the region is one exact affine segment whose parameter is the world distance
            m, n = self.shell, self.inner
            og[:, kb] = m + (y0 + 1) * (n / 2)
            dg[:, kb] = dy * (n / 2)
            tn[:, kb] = t_in
            tf[:, kb] = torch.where(hits_box, t_out, t_in)
        og, dg = og.reshape(-1, 3), dg.reshape(-1, 3)
        tn, tf = tn.reshape(-1), tf.reshape(-1)
        # chords' own parameter runs over [0, 1); the uniform region's is world distance
        tn, tf = _clip(og, dg, tn, tf, self.res)
        ray = torch.arange(R, device=dev).repeat_interleave(P)
        return Segments(og, dg, tn, tf, ray)

    def tube_radii(self) -> torch.Tensor:
        """``[M]`` region-normalised world radii of the shell's tube planes (grid planes
        ``u = M + 2K + N + j + 1/2``, the quads' planes through the shell cells' centres)."""
        j = torch.arange(self.shell, dtype=torch.float64)
        rho = 1 + (j + 0.5) / self.shell
        return (1 / (1 - (rho - 1) * (1 - 1 / self.far))).float()

    def _tube_crossings(self, y0, dy, t_in, t_out, near):
        """World distances ``([R, M] before, [R, M] after)`` at which rays cross the tube
        cubes before the linear region (entering them, whole rays only) and after it (leaving
        them), sorted, ``inf`` where there is none."""
        r = self.tube_radii().to(y0)  # [M]
        safe = torch.where(dy.abs() > 1e-12, dy, torch.full_like(dy, 1e-12))
        a = (-r[None, :, None] - y0[:, None]) / safe[:, None]  # [R, M, 3]
        b = (r[None, :, None] - y0[:, None]) / safe[:, None]
        t_en = torch.minimum(a, b).amax(-1)
        t_ex = torch.maximum(a, b).amin(-1)
        crosses = t_ex > t_en
        inf = torch.full_like(t_en, float("inf"))
        outside = y0.abs().amax(-1, keepdim=True) > r[None]
        before = torch.where(crosses & outside & (t_en > near) & (t_en < t_in[:, None]), t_en, inf)
        if self.chords_before == 0:
            before = inf
        after = torch.where(crosses & (t_ex > near) & (t_ex > t_out[:, None]), t_ex, inf)
        return before.sort(1).values, after.sort(1).values

    def _tube_segments(self, origins, dirs, tb, tl, ta, t_in, t_out, hits_box):
        """Segments of :meth:`segments` in ``tubes`` mode: short chords across the tube planes
        at the crossings ``tb``/``ta`` ``[R, M]``, the linear region's pieces between ``tl``."""
        dev, R = origins.device, origins.shape[0]
        M = tb.shape[1]
        cross = torch.cat([tb, ta], 1)  # [R, 2M]
        live = torch.isfinite(cross)
        tc = torch.where(live, cross, torch.zeros_like(cross))
        # half-length: a small fraction of the crossing's distance from the centre (world)
        y_at = (origins[:, None] + tc[..., None] * dirs[:, None] - self.centre.to(origins)) / self.half
        delta = 1e-3 * self.half * y_at.abs().amax(-1).clamp(min=1.0)
        pa = origins[:, None] + (tc - delta)[..., None] * dirs[:, None]
        pb = origins[:, None] + (tc + delta)[..., None] * dirs[:, None]
        ua, ub = self.to_grid(pa), self.to_grid(pb)
        ul = self.to_grid(origins[:, None] + tl[..., None] * dirs[:, None])
        og = torch.cat([ua[:, :M], ul[:, :-1], ua[:, M:]], 1)
        dg = torch.cat([ub[:, :M] - ua[:, :M], ul[:, 1:] - ul[:, :-1], ub[:, M:] - ua[:, M:]], 1)
        lin_len = tl[:, 1:] - tl[:, :-1]
        tf = torch.cat([live[:, :M].float(), (lin_len > 0).float(), live[:, M:].float()], 1)
        P = og.shape[1]
        tn = torch.zeros(R, P, device=dev)
        kb = M
        if self.margin == 0:
            m, n = self.shell, self.inner
            y0 = (origins - self.centre.to(origins)) / self.half
            og[:, kb] = m + (y0 + 1) * (n / 2)
            dg[:, kb] = dirs / self.half * (n / 2)
            tn[:, kb] = t_in
            tf[:, kb] = torch.where(hits_box, t_out, t_in)
        og = torch.where(torch.isfinite(og), og, torch.zeros_like(og)).reshape(-1, 3)
        dg = torch.where(torch.isfinite(dg), dg, torch.zeros_like(dg)).reshape(-1, 3)
        tn, tf = tn.reshape(-1), tf.reshape(-1)
        tn, tf = _clip(og, dg, tn, tf, self.res)
        ray = torch.arange(R, device=dev).repeat_interleave(P)
        return Segments(og, dg, tn, tf, ray)

    def outer_cube(self):
        return self.centre, self.far * self.half

    def object_entry(self, origins, dirs):
        """Where each ray enters the object cube (``inf``: it misses it; 0 from inside)."""
        one = torch.ones(3, device=origins.device)
        y0 = (origins - self.centre.to(origins)) / self.object_half
        t_in, t_out = ray_box(y0, dirs / self.object_half, -one, one)
        return torch.where(t_out > t_in, t_in, torch.full_like(t_in, float("inf")))

    def curved_cells(self):
        """The shell (the linear region is piecewise affine)."""
        g, m = self.res, self.shell
        inside = (torch.arange(g) >= m) & (torch.arange(g) < g - m)
        return ~(inside[:, None, None] & inside[None, :, None] & inside[None, None, :]).reshape(-1)

    def object_distance(self, x):
        y = ((x - self.centre.to(x)).abs() - self.object_half).clamp(min=0)
        return y.norm(dim=-1)

    def _quad_centres_z(self):
        """Contracted coordinates ``[3, G^3, 3]`` of every quad's centre, by axis and corner cell:
        the quad of axis ``a`` at cell ``q`` lies in the plane ``u_a = q_a + 1/2`` (its vertices
        are cell centres) and is centred at ``q + 1/2 + (e_u + e_v) / 2``."""
        g = self.res
        ax = torch.arange(g, dtype=torch.float32)
        q = torch.stack(torch.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3)
        out = []
        for a in range(3):
            c = q + 1.0
            c[:, a] = q[:, a] + 0.5
            out.append(self._u_to_z(c))
        return torch.stack(out)

    def quad_mask(self):
        """In the shell only the quads across the contraction's radius: MobileNeRF's "tubes",
        faces of constant max-norm radius. A radial quad there spans up to ``far`` radii along
        a viewing direction -- from any camera off the centre, a long streak -- and a
        background needs none: every ray outwards crosses the tube faces. A tube face is flat
        in the world too (a face of a cube), so the mesh shows what the model traced."""
        z = self._quad_centres_z().abs()  # [3, G^3, 3]
        rho = z.amax(-1)
        axis = torch.arange(3)[:, None]
        own = z.gather(-1, axis[:, :, None].expand(3, z.shape[1], 1))[..., 0]
        return ((rho <= 1.0 + 1e-6) | (own >= rho - 1e-6)).reshape(-1)

    def deformable(self):
        """Only the linear region's cells: a shell cell spans a stretch of depth that grows to
        infinity, so half a cell of offset there moves a vertex by a large world distance."""
        g, m = self.res, self.shell
        inside = (torch.arange(g) >= m) & (torch.arange(g) < g - m)
        return (inside[:, None, None] & inside[None, :, None] & inside[None, None, :]).reshape(-1)

    def _like(self, **kw) -> "ContractedSpace":
        d = {"centre": self.centre, "half": self.half, "inner": self.inner, "shell": self.shell, "far": self.far,
             "chords": self.chords, "chords_before": self.chords_before, "object_half": self.object_half,
             "margin": self.margin, "tubes": self.tubes}
        d.update(kw)
        return ContractedSpace(**d)

    def with_resolution(self, n):
        shell = max(1, round(n * self.shell / self.inner))
        margin = max(1, round(n * self.margin / self.inner)) if self.margin else 0
        before = max(4, shell) if self.chords_before else 0
        return self._like(inner=n, shell=shell, margin=margin, chords=max(4, shell), chords_before=before)

    def whole_rays(self):
        """Chords through the shell between the camera and the region as well (what a model
        trained without them skips: see docs/scene-spaces.md); one per shell cell."""
        if self.chords_before >= self.shell:
            return self
        return self._like(chords_before=max(self.shell, 4))

    def to_dict(self):
        return {"kind": self.kind, "centre": self.centre.tolist(), "half": self.half, "inner": self.inner,
                "shell": self.shell, "far": self.far, "chords": self.chords, "chords_before": self.chords_before,
                "object_half": self.object_half, "margin": self.margin, "tubes": self.tubes}


class NDCSpace(SceneSpace):
    """Normalised device coordinates of a reference camera (forward-facing scenes).

    A world point ``p`` in the reference camera's frame (OpenGL axes, looking along ``-z``) has
    ``ndc = (-fx/(W/2) p_x/p_z, -fy/(H/2) p_y/p_z, 1 + 2 near / p_z)``: ``near`` maps to
    ``z = -1``, depth ``far`` to ``1 - 2 near / far``. The grid spans ``[-extent, extent]`` in
    x and y (other views look a little past the reference frustum) and ``[-1, z(far)]`` in z.
    Projective: lines and planes stay lines and planes, so one segment per ray is exact.

    Args: ``c2w [4, 4]`` reference camera; ``focal (fx, fy)``, ``size (W, H)`` in pixels;
        ``near``, ``far`` depths (world units); ``extent``; ``res`` cells per axis.
    """

    kind = "ndc"

    def __init__(self, c2w, focal, size, near: float, far: float, res: int, extent: float = 1.25):
        self.c2w = torch.as_tensor(c2w, dtype=torch.float32).reshape(4, 4).clone()
        self.w2c = torch.linalg.inv(self.c2w.double()).float()
        self.focal = [float(f) for f in focal]
        self.size = [float(s) for s in size]
        self.near, self.far, self.res, self.extent = float(near), float(far), int(res), float(extent)
        self.ax = self.focal[0] / (self.size[0] / 2)
        self.ay = self.focal[1] / (self.size[1] / 2)
        self.z_hi = 1 - 2 * self.near / self.far
        self.lo = torch.tensor([-self.extent, -self.extent, -1.0])
        self.span = torch.tensor([2 * self.extent, 2 * self.extent, self.z_hi + 1.0])
        self.centre = self.c2w[:3, 3] + self.c2w[:3, 2] * (-0.5 * (near + far))
        self.half = 0.5 * (far - near)

    def to(self, device):
        for k in ("c2w", "w2c", "lo", "span", "centre"):
            setattr(self, k, getattr(self, k).to(device))
        return self

    def _cam(self, x):
        return x @ self.w2c[:3, :3].T.to(x) + self.w2c[:3, 3].to(x)

    def to_grid(self, x):
        p = self._cam(x)
        pz = torch.minimum(p[..., 2], torch.full_like(p[..., 2], -1e-6))
        ndc = torch.stack([-self.ax * p[..., 0] / pz, -self.ay * p[..., 1] / pz, 1 + 2 * self.near / pz], -1)
        return (ndc - self.lo.to(x)) / self.span.to(x) * self.res

    def to_world(self, u):
        ndc = u / self.res * self.span.to(u) + self.lo.to(u)
        pz = 2 * self.near / (ndc[..., 2] - 1).clamp(max=-1e-6)
        p = torch.stack([-ndc[..., 0] * pz / self.ax, -ndc[..., 1] * pz / self.ay, pz], -1)
        return p @ self.c2w[:3, :3].T.to(u) + self.c2w[:3, 3].to(u)

    def segments(self, origins, dirs, near=0.0):
        R = origins.shape[0]
        po = self._cam(origins)
        pd = dirs @ self.w2c[:3, :3].T.to(dirs)
        toward = pd[:, 2] < -1e-6  # rays that go deeper into the scene
        safe = torch.where(toward, pd[:, 2], torch.full_like(pd[:, 2], -1.0))
        t_a = ((-self.near - po[:, 2]) / safe).clamp(min=near)
        t_b = ((-self.far - po[:, 2]) / safe).clamp(min=near)
        ok = toward & (t_b > t_a)
        # the chord between the two depths is the exact image of the ray (projective map)
        ua = self.to_grid(origins + t_a[:, None] * dirs)
        ub = self.to_grid(origins + t_b[:, None] * dirs)
        og, dg = ua, ub - ua
        tn = torch.zeros(R, device=origins.device)
        tf = ok.float()
        tn, tf = _clip(og, dg, tn, tf, self.res)
        return Segments(og, dg, tn, tf, torch.arange(R, device=origins.device))

    def with_resolution(self, n):
        return NDCSpace(self.c2w, self.focal, self.size, self.near, self.far, n, self.extent)

    def to_dict(self):
        return {"kind": self.kind, "c2w": self.c2w.tolist(), "focal": self.focal, "size": self.size,
                "near": self.near, "far": self.far, "res": self.res, "extent": self.extent}


def space_from_dict(d: dict) -> SceneSpace:
    """Rebuild a space saved by :meth:`SceneSpace.to_dict`."""
    d = dict(d)
    kind = d.pop("kind")
    classes = {"box": BoxSpace, "contract": ContractedSpace, "ndc": NDCSpace}
    if kind not in classes:
        raise ValueError(f"unknown scene space {kind!r} (known: {', '.join(classes)})")
    return classes[kind](**d)


def shell_cells(inner: int, fraction: float) -> int:
    """Shell cells per side for an inner resolution (at least 2, so coarse grids keep a shell)."""
    return max(2, int(math.ceil(inner * fraction)))


def reference_pose(c2w: torch.Tensor) -> torch.Tensor:
    """``[4, 4]`` mean camera of poses ``c2w [N, 4, 4]`` (OpenGL axes): mean centre, mean back
    axis, the mean up axis made orthogonal to it (the LLFF "average pose")."""
    c2w = c2w.double()
    back = torch.nn.functional.normalize(c2w[:, :3, 2].mean(0), dim=0)
    up = c2w[:, :3, 1].mean(0)
    right = torch.nn.functional.normalize(torch.linalg.cross(up, back), dim=0)
    up = torch.linalg.cross(back, right)
    out = torch.eye(4, dtype=torch.float64)
    out[:3, 0], out[:3, 1], out[:3, 2], out[:3, 3] = right, up, back, c2w[:, :3, 3].mean(0)
    return out.float()


def space_for_scene(scene, cfg) -> SceneSpace:
    """The scene space for a scene's kind -- the one place where a kind becomes a warp.

    - ``object`` with a known background (synthetic, masked): :class:`BoxSpace` over the cube
      around ``scene_box``;
    - ``object`` photographed in its surroundings (no background), ``unbounded``: the same
      cube at full resolution plus a contracted shell to ``cfg.far`` cube radii;
    - ``room``: the cube around the room's box plus a shell to 4 radii (what windows and doors
      show);
    - ``forward``: NDC of the mean camera, depths from the scene's bounds (LLFF ``bounds``) or
      from its box, seen from that camera.

    ``cfg``: the :class:`~heritage_nerf.models.feature_mesh.ModelConfig` (``resolution``,
    ``shell``, ``far``).
    """
    centre, half = scene.cube()
    n = cfg.resolution
    if scene.kind == "forward":
        ref = reference_pose(scene.c2w)
        bounds = scene.meta.get("bounds")
        if bounds:
            near, far = 0.9 * float(bounds[0]), 1.2 * float(bounds[1])
        else:
            lo, hi = scene.scene_box[0].double(), scene.scene_box[1].double()
            corners = torch.stack([torch.where(torch.tensor([(i >> k) & 1 for k in range(3)]).bool(), hi, lo)
                                   for i in range(8)])
            depth = -((corners - ref[:3, 3].double()) @ ref[:3, 2].double())
            far = float(depth.max()) * 1.2
            near = max(float(depth.min()) * 0.9, 1e-3 * far)
        k = scene.intrinsics.double().mean(0)
        return NDCSpace(ref, (float(k[0]), float(k[1])), (float(k[2] * 2), float(k[3] * 2)), near, far, n)
    if scene.kind == "object" and scene.background is not None:
        return BoxSpace(centre, half, n)
    far = 4.0 if scene.kind == "room" else float(cfg.far)
    shell = shell_cells(n, cfg.shell)
    margin = int(math.ceil(n * cfg.margin)) if cfg.margin > 0 and cfg.box_scale > 1 else 0
    return ContractedSpace(centre, half * cfg.box_scale, n, shell, far,
                           chords_before=max(shell, 4) if cfg.shell_before else 0, object_half=half,
                           margin=margin, tubes=cfg.shell_tubes)
