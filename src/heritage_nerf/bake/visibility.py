"""Which quads the asset keeps: the first opaque surface of some training sub-pixel, in pieces
big enough to be surface.

The binary model renders a (sub-)pixel with its first opaque hit (binary opacity at the hit's
nearest texel, as ``FeatureMesh.render(binary=True, quantize=True)``), so a quad that is never
the first opaque hit of a ray is never seen and is dropped. The rays are training sub-pixels on a
lattice as fine as the quads in each view need (bake/sampling), plus, for bounded objects, a
bounded number of cameras on a sphere around the object (the back of an object must not be cut
away where the training views are sparse). Each ray is traced in the model's search grid (the
trainer's ``occupancy_binary``) with early ray termination: the compiled tracer stops at the
first hit it finds opaque, so a ray costs the hits in front of the surface, not the ~100 a
contracted grid holds behind it. The first-opaque quads are then pruned (bake/prune): pieces that
only the extra cameras see, and pieces of fewer than ``min_component`` quads.

Counts reported (all in quads unless said otherwise):

- ``candidates``: valid quads of the grid with at least one of their four cells in the model's
  search grid (``occupancy_binary`` once opacity is frozen, else ``occupancy``) -- every quad a
  ray could hit;
- ``hit``: candidates a baking ray reported: hits with opacity above 0.499 (the tracer's
  margin), up to the ray's first opaque hit;
- ``first_opaque``: quads that are the first opaque hit of a baking ray, of which
  ``extra_only`` only of extra-camera rays;
- ``pruned_unseen`` / ``pruned_small`` (and ``*_components``): what each pruning rule removed;
- ``kept``: what stays, ``first_opaque - pruned_unseen - pruned_small``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import torch

from heritage_nerf.bake import sampling
from heritage_nerf.bake.prune import MIN_COMPONENT, Pruned, prune
from heritage_nerf.bake.sampling import look_at, sphere_cameras  # noqa: F401  (public here too)
from heritage_nerf.functional import quads
from heritage_nerf.functional.quads import candidate_quads as candidate_mask  # noqa: F401  (public here too)
from heritage_nerf.models.views import Camera
from heritage_nerf.models.visible import MARGIN_ALPHA, first_opaque, search_grid  # noqa: F401  (public here too)


@dataclass
class Visibility:
    """Result of :func:`find_visible`."""

    kept: torch.Tensor
    """``[Q]`` int64 sorted ids of the kept quads (after pruning)."""
    candidates: int
    hit: int
    first_opaque: int
    """Quads that are the first opaque hit of some ray, before pruning."""
    extra_only: int
    """Of those, quads only extra-camera rays saw."""
    pruned: Pruned
    views: int
    """Cameras traced (extra ones included)."""
    rays: int
    """Rays traced (pilot lattices included)."""
    rays_full: int
    """Rays of every sub-pixel of every camera (what a full-resolution bake traces)."""
    overflow: int
    """Rays whose hits were cut at the model's ``max_hits``."""
    strides: list[int] = field(default_factory=list)
    """Lattice stride (sub-pixels) of each camera."""
    seconds: dict = field(default_factory=dict)
    """``pilot`` (with the opaque grid), ``trace``, ``prune`` seconds; ``opaque_grid`` whether
    the lattices were traced in :func:`opaque_grid` (then also ``opaque_quads``,
    ``opaque_cells``, ``opaque_grid_s``)."""
    occluding: int = 0
    """First-opaque quads removed because they stand in front of what the model shows a
    training camera (:func:`_occluders`)."""
    seen_by: torch.Tensor | None = None
    """``[Q]`` int32, aligned with ``kept``: training cameras whose traced rays have the quad as
    their first opaque hit (the evidence map, bake/evidence)."""
    px_per_unit: torch.Tensor | None = None
    """``[Q]`` float32, aligned with ``kept``: the best sampling of the quad over those cameras,
    image pixels (at the training downscale) per world unit of its side (0: none saw it)."""


@torch.no_grad()
def opaque_grid(model, patch: int, chunk: int = 1 << 17) -> tuple[torch.Tensor, int]:
    """The search grid cut to what a binary ray can stop at: ``(grid [N^3] bool, quads)``.

    A binary ray stops at a quad only where the texel it reads is opaque, so a candidate quad
    none of whose ``P x P`` texels is opaque (``FeatureMesh.opaque_capable``, with the margin
    :data:`MARGIN_ALPHA` below 0.5) never ends one, and a cell in which no other quad can
    either is dead weight for the walk. The grid kept is the search grid's cells that are one
    of the four cells of such an *opaque-capable* quad; ``quads`` counts those quads.

    Exact: a quad lies inside its four cells (functional/quads clamps the offsets), so a hit on
    an opaque-capable quad is found in a cell of this grid whenever the full search grid finds
    it, and every first opaque hit is on such a quad. The walk now skips the transparent rest
    (in a real scene's contracted shell, most of what a ray crosses before its surface).
    """
    occ = search_grid(model)
    cand = candidate_mask(occ, model.res).nonzero()[:, 0]
    capable = cand[model.opaque_capable(cand, MARGIN_ALPHA, chunk, patch)]
    grid = torch.zeros_like(occ)
    grid[quads.quad_corner_cells(capable, model.res).reshape(-1)] = True
    return grid & occ, int(capable.shape[0])


class _Tracer:
    """Traces rays in chunks into the kept / hit masks and counts them."""

    def __init__(self, model, chunk: int, progress, total: int):
        n3 = 3 * model.res ** 3
        dev = model.table.device
        self.model, self.chunk, self.progress, self.total = model, chunk, progress, total
        self.grid = search_grid(model)
        self.kept_train = torch.zeros(n3, dtype=torch.bool, device=dev)
        self.kept_extra = torch.zeros_like(self.kept_train)
        self.hit = torch.zeros_like(self.kept_train)
        self.rays = self.overflow = 0

    def run(self, origins: torch.Tensor, dirs: torch.Tensor, extra: bool) -> torch.Tensor:
        """Trace ``[R, 3]`` rays; returns their first opaque quads ``[R]`` (-1: none)."""
        out = []
        kept = self.kept_extra if extra else self.kept_train
        for a in range(0, origins.shape[0], self.chunk):
            first, h, over = first_opaque(self.model, origins[a:a + self.chunk], dirs[a:a + self.chunk],
                                          occupancy=self.grid)
            kept[first[first >= 0]] = True
            self.hit[h] = True
            self.overflow += int(over)
            self.rays += first.shape[0]
            out.append(first)
            if self.progress:
                self.progress(min(self.rays, self.total), self.total)
        return torch.cat(out) if out else torch.zeros(0, dtype=torch.long)


def _occluders(model, tracer: "_Tracer", cameras: list[Camera], strides: list[int], supersample: int,
               chunk: int) -> torch.Tensor:
    """``[3 N^3]`` bool: quads a training camera would see *in front of* the model's surface.

    A mesh is seen along whole rays, but a scene space may leave part of each ray out of
    training: the contracted space does not trace the shell between a camera and the object box
    (docs/scene-spaces.md). A shell quad there is never seen, hence never trained, from that
    camera, yet it can be the first opaque hit of another camera for which it lies beyond the
    box. Kept, it stands as a floater in front of the first camera's view (the fox: 98 % of the
    pixels where asset and model disagreed). Each training camera's lattice is traced again with
    :meth:`SceneSpace.whole_rays`; a quad that is a ray's first opaque hit there but not in the
    model's own trace stands in front of what the model shows, and is removed. A space that
    already traces whole rays costs nothing here.
    """
    n3 = 3 * model.res ** 3
    out = torch.zeros(n3, dtype=torch.bool, device=model.table.device)
    own, whole = model.space, model.space.whole_rays()
    if whole is own:
        return out
    dev = model.table.device
    for cam, stride in zip(cameras, strides):
        o, d = sampling.lattice_rays(cam, supersample, stride, dev)
        for a in range(0, o.shape[0], chunk):
            oa, da = o[a:a + chunk], d[a:a + chunk]
            f_own, _, _ = first_opaque(model, oa, da, occupancy=tracer.grid)
            model.space = whole
            try:
                f_whole, _, _ = first_opaque(model, oa, da, occupancy=tracer.grid)
            finally:
                model.space = own
            front = (f_whole >= 0) & (f_whole != f_own)
            # any such ray removes the quad: a vote against the rays that see it first (fox:
            # 15.5 dB baked) keeps more floaters than it saves holes (17.3 dB)
            out[f_whole[front]] = True
    return out


OPAQUE_GRID_SHARE = 0.3
"""Auto mode builds :func:`opaque_grid` when its estimated cost is below this share of the
estimated cost of the rays still to trace (it saved 45 % of the trace on a real scene)."""


def _worth_opaque_grid(model, cand: int, pilot_cpu: float, pilot_rays: int, main_rays: int) -> bool:
    """Time :func:`opaque_grid`'s texel test on a sample of quads and compare (CPU seconds)."""
    if main_rays == 0 or pilot_rays == 0 or cand == 0:
        return False
    occ = search_grid(model)
    ids = candidate_mask(occ, model.res).nonzero()[:, 0]
    sample = ids[torch.linspace(0, ids.shape[0] - 1, min(2048, ids.shape[0])).long()]
    c0 = time.process_time()
    model.opaque_capable(sample, MARGIN_ALPHA)
    per_quad = (time.process_time() - c0) / sample.shape[0]
    return per_quad * ids.shape[0] < OPAQUE_GRID_SHARE * pilot_cpu / pilot_rays * main_rays


@torch.no_grad()
def find_visible(model, cameras: list[Camera], supersample: int = 2, *, extra: list[Camera] | None = None,
                 min_component: int = MIN_COMPONENT, full: bool = False, opaque: bool | None = None,
                 chunk: int = 1 << 15, progress=None) -> Visibility:
    """Trace the training ``cameras`` (and ``extra`` ones) and keep the first-opaque quads.

    Args:
        model: the trained FeatureMesh (its device is used).
        cameras: training cameras; ``extra``: more cameras (around a bounded object), whose
            quads stay only when they extend a piece some training ray sees (bake/prune).
        supersample: sub-samples per pixel side (the viewer's); the rays are these sub-pixels.
        min_component: smallest piece kept, in quads (bake/prune; 0: no size rule).
        full: trace every sub-pixel of every camera in the search grid (stride 1, no pilot,
            no :func:`opaque_grid`), the reference.
        opaque: trace the lattices after the pilots in :func:`opaque_grid` (True), in the search
            grid (False), or whichever the pilots' timing says is cheaper (None). Same result.
        chunk: rays traced at once (memory: the trace holds ``[chunk, hits per ray]``).
        progress: optional ``progress(done_rays, total_rays)``, after every chunk. The total is
            an upper bound (every pilot ray plus every sub-pixel) until the pilots have set each
            camera's stride, then exact: the fraction only grows.
    """
    dev = model.table.device
    extra = list(extra or [])
    cams = list(cameras) + extra
    is_extra = [False] * len(cameras) + [True] * len(extra)
    n_all = [sampling.lattice_size(c, supersample, 1) for c in cams]
    cand = int(candidate_mask(search_grid(model), model.res).sum())
    t0 = time.monotonic()
    info = {"opaque_grid": False}
    seen = [[] for _ in cams]  # per camera: its rays' first opaque quads (the evidence map)
    if full:
        strides = [1] * len(cams)
        pilots = [None] * len(cams)
        tracer = _Tracer(model, chunk, progress, sum(n_all))
    else:
        pilots = [sampling.pilot_stride(c, supersample) for c in cams]
        n_pilot = sum(sampling.lattice_size(c, supersample, k) for c, k in zip(cams, pilots))
        tracer = _Tracer(model, chunk, progress, n_pilot + sum(n_all))
        strides = []
        c0 = time.process_time()
        for i, (c, k, x) in enumerate(zip(cams, pilots, is_extra)):
            o, d = sampling.lattice_rays(c, supersample, k, dev)
            first = tracer.run(o, d, x)
            if not x:  # the evidence counts training photos only
                seen[i].append(first[first >= 0])
            hits = first[first >= 0]
            areas = sampling.projected_area(sampling.quad_world_corners(model, hits), c) if hits.numel() else first[:0]
            strides.append(sampling.choose_stride(areas.float(), supersample, k))
        pilot_cpu = time.process_time() - c0
        # exact total from here on: the main lattices of the cameras whose stride is below their pilot's
        main = sum(sampling.lattice_size(c, supersample, s, k) for c, s, k in zip(cams, strides, pilots) if s < k)
        tracer.total = tracer.rays + main
        if progress:
            progress(tracer.rays, tracer.total)
        if opaque is None:
            opaque = _worth_opaque_grid(model, cand, pilot_cpu, tracer.rays, main)
        if opaque and main:
            t_grid = time.monotonic()
            tracer.grid, info["opaque_quads"] = opaque_grid(model, model.patch)
            info.update(opaque_grid=True, opaque_cells=int(tracer.grid.sum()),
                        opaque_grid_s=time.monotonic() - t_grid)
    t1 = time.monotonic()
    for i, (c, s, k, x) in enumerate(zip(cams, strides, pilots, is_extra)):
        if k is not None and s >= k:
            continue  # the pilot lattice was as fine as this view needs
        o, d = sampling.lattice_rays(c, supersample, s, dev, skip=k)  # the pilot's rays are done
        first = tracer.run(o, d, x)
        if not x:
            seen[i].append(first[first >= 0])
    t2 = time.monotonic()
    train_strides = [s if k is None else min(s, k) for s, k in zip(strides[:len(cameras)], pilots[:len(cameras)])]
    occluding = _occluders(model, tracer, list(cameras), train_strides, supersample, chunk)
    n_occluding = int((occluding & (tracer.kept_train | tracer.kept_extra)).sum())
    tracer.kept_train &= ~occluding
    tracer.kept_extra &= ~occluding
    t_occ = time.monotonic()
    any_kept = tracer.kept_train | tracer.kept_extra
    ids = any_kept.nonzero()[:, 0]
    pr = prune(ids, tracer.kept_train.index_select(0, ids), model.res, min_component)
    kept = ids[pr.keep]
    seen_by, ppu = evidence(model, kept.to(dev), list(cameras), seen[:len(cameras)])
    t3 = time.monotonic()
    return Visibility(kept.cpu(), cand, int(tracer.hit.sum()), int(ids.shape[0]) + n_occluding,
                      int((tracer.kept_extra & ~tracer.kept_train).sum()), pr, len(cams), tracer.rays,
                      sum(n_all), tracer.overflow, strides,
                      {"pilot": t1 - t0, "trace": t2 - t1, "occluders": t_occ - t2, "prune": t3 - t_occ, **info},
                      n_occluding, seen_by.cpu(), ppu.cpu())


def evidence(model, kept: torch.Tensor, cameras: list[Camera], seen: list[list[torch.Tensor]]):
    """How well the training photos saw each kept quad: ``(seen_by [Q] int32, px_per_unit [Q])``.

    ``seen[i]``: first-opaque quad ids of camera ``i``'s traced rays (repeats). A camera counts
    once per quad it shows as the first opaque surface of one of its rays; its sampling of the
    quad is ``sqrt(projected area in pixels / world area)``, pixels per world unit, and the best
    over the cameras is kept (what limits the detail the texture could learn there).
    """
    dev = kept.device
    count = torch.zeros(kept.shape[0], dtype=torch.int32, device=dev)
    best = torch.zeros(kept.shape[0], dtype=torch.float32, device=dev)
    if kept.numel() == 0:
        return count, best
    corners = sampling.quad_world_corners(model, kept).double()
    # world area of the planar-ish quadrilateral: half the cross product of its diagonals
    area = 0.5 * torch.linalg.cross(corners[:, 2] - corners[:, 0], corners[:, 3] - corners[:, 1]).norm(dim=-1)
    for cam, ids in zip(cameras, seen):
        if not ids:
            continue
        u = torch.unique(torch.cat(ids))
        pos = torch.searchsorted(kept, u).clamp(max=kept.shape[0] - 1)
        ok = kept[pos] == u
        pos = pos[ok]
        if pos.numel() == 0:
            continue
        count[pos] += 1
        px = sampling.projected_area(corners[pos], cam)
        ppu = torch.sqrt(px / area[pos].clamp(min=1e-18)).float()
        ppu = torch.where(torch.isfinite(ppu), ppu, torch.zeros_like(ppu))  # behind the camera: no figure
        best[pos] = torch.maximum(best[pos], ppu)
    return count, best
