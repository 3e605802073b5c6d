"""The hash-coded feature texture mesh: parameters, occupancy, and rendering of rays.

Parameters: per-cell vertex offsets ``[N^3, 3]`` (grid units), the feature table ``[T, F]``
(corner features, see functional/hashgrid), and three MLPs (opacity, 8-d texture feature, colour).
Buffers: the occupancy grid (cells worth searching) with its running max-opacity values, and,
once opacity is frozen for the last stage, a frozen copy of the table that the opacity branch
reads (so fine-tuning texture features cannot move the geometry).

A ray is rendered by tracing every quad it crosses in occupied cells (functional/quads), evaluating
the features at each hit, and alpha-compositing the depth-sorted hits (functional/composite).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from heritage_nerf.functional import composite as comp
from heritage_nerf.functional import hashgrid, multires, quads
from heritage_nerf.functional.early_stop import OpacityField, StopRule
from heritage_nerf.functional.rowgrad import RowGrad, gather_rows
from heritage_nerf.models.mlps import MLP, ColourMLP
from heritage_nerf.models.sky import Sky
from heritage_nerf.models.space import BoxSpace, SceneSpace

TEXTURE_DIM = 8  # features baked into two RGBA textures


@dataclass
class ModelConfig:
    """Shape of the feature mesh."""

    resolution: int = 128
    """Cells per axis of the quad grid (the paper: 128)."""
    feature_dim: int = 8
    """Width F of the hash-table feature vectors."""
    table_size: int = 0
    """Slots T of the feature table; 0 = one slot per grid corner, (N+1)^3 (one-to-one)."""
    hidden: int = 32
    """Hidden width of the opacity and texture-feature MLPs."""
    colour_hidden: int = 16
    """Hidden width of the colour MLP (the one the browser runs)."""
    colour_layers: int = 2
    """Hidden layers of the colour MLP (11 -> 16 -> 16 -> 3 by default)."""
    init_opacity: float = 0.1
    """Opacity of every hit at initialisation (small, so early rays see through the grid)."""
    patch: int = 17
    """Texels per side of a quad's texture patch (quantisation-aware training and baking)."""
    texel_filter: str = "bilinear"
    """How the shipped model reads its texels (quantisation-aware finishing, the bake's manifest,
    the viewer): ``"bilinear"`` blends the 8-bit features of the four texel centres around a
    hit, over those that are occupied (docs/asset-format.md, "Texel filter"); ``"nearest"``
    reads one texel (blocks of a texel's size on close views). Opacity is the nearest texel's
    either way."""
    max_hits: int = 0
    """Hits kept per ray segment (nearest first); 0 = 4 N."""
    shell: float = 0.25
    """Unbounded and room scenes: cells per side of the contracted outer shell, as a fraction of
    ``resolution`` (the object box keeps all ``resolution`` cells; the grid is N + 2 shell)."""
    far: float = 16.0
    """Unbounded scenes: the contracted shell reaches this many box radii from the centre
    (rooms: 4); rays beyond it see the background."""
    sky: int = 0
    """Contracted spaces: lattice points per face side of the sky (models/sky), an opaque cube of
    texture features where the grid ends, on which every ray that gets through ends (baked as
    quads); 0 = such rays see one constant background colour."""
    texture_levels: int = 0
    """Levels of the multi-resolution hash encoding the texture branch reads besides the corner
    features (functional/multires); 0 = corner features only (the seed's single-resolution
    grid: texture detail limited to the quad grid's corners)."""
    texture_features: int = 2
    """Features per level of that encoding."""
    texture_base: int = 16
    """Cells per axis of its coarsest level, across the whole grid."""
    texture_finest: int = 0
    """Cells per axis of its finest level across the whole grid; 0 = one per texel,
    ``grid cells x (patch - 1)`` (the texture cannot hold finer detail than its texels)."""
    texture_log2_table: int = 17
    """At most ``2^k`` rows per level (finer levels are hashed into them)."""
    box_scale: float = 1.0
    """Contracted spaces: the linear (uncontracted) region is the scene's cube scaled by this;
    the object region stays the scene's cube. The shell then reaches ``far`` of the region's
    radii."""
    margin: float = 0.0
    """Contracted spaces with ``box_scale > 1``: cells per side between the object cube and the
    linear region's edge, as a fraction of ``resolution`` (the object cube keeps ``resolution``
    cells; models/space.ContractedSpace); 0 = the region is uniform, ``resolution`` cells across
    it all."""
    shell_before: bool = False
    """Contracted spaces: trace the shell between each camera and the object box too (whole
    rays, one chord per shell cell), so that what the mesh shows in front of the box from any
    camera is what the model was trained to show (docs/scene-spaces.md). False: rays start at
    the box (or where they pass closest to it); that stretch is left unmodelled."""
    shell_tubes: bool = False
    """Contracted spaces: in the shell, only quads across the radius (SceneSpace.quad_mask) and
    no vertex offsets (SceneSpace.deformable), as MobileNeRF's background tubes; False = every
    quad, every offset (the seed's grid: radial streaks in the shell)."""

    @property
    def slots(self) -> int:
        return self.table_size or (self.resolution + 1) ** 3

    def texture_layout(self, grid_res: int) -> "multires.Levels | None":
        """The texture encoding's levels for a grid of ``grid_res`` cells per axis (None: off)."""
        if self.texture_levels <= 0:
            return None
        finest = self.texture_finest or grid_res * max(1, self.patch - 1)
        base = min(self.texture_base, finest)
        return multires.levels(self.texture_levels, self.texture_features, base, finest, self.texture_log2_table)


class FeatureMesh(nn.Module):
    """Grid of quads with learnable vertex offsets and hash-coded features.

    Args:
        cfg: the model shape.
        centre: ``[3]`` world centre of the training cube (when no ``space`` is given).
        half: half the cube's side (world units).
        space: where the grid sits in the world (models/space); default: the affine cube
            ``centre +- half`` at ``cfg.resolution``. The grid has ``space.res`` cells per axis.
    """

    def __init__(self, cfg: ModelConfig, centre=None, half: float | None = None, *,
                 space: SceneSpace | None = None):
        super().__init__()
        self.cfg = cfg
        # Texels per quad side of the shipped model (quantised finishing, opacity at texels, the
        # bake). Starts at cfg.patch; training may raise it for the last stage from the photos'
        # pixel footprint (training/texels), so it is saved with the state, not the config.
        self.patch = int(cfg.patch)
        self.texel_filter = texel_filter_name(cfg.texel_filter)
        if space is None:
            space = BoxSpace(centre, half, cfg.resolution)
        self.space = space
        n = space.res
        self.res = n
        self.register_buffer("centre", space.centre.float().reshape(3).clone())
        self.register_buffer("half_size", torch.tensor(float(space.half)))
        self.register_buffer("cell_centres", quads.cell_centres(n), persistent=False)
        self.offsets = nn.Parameter(torch.zeros(n ** 3, 3))
        self.table = nn.Parameter(torch.empty(cfg.slots, cfg.feature_dim).uniform_(-1e-4, 1e-4))
        # Texture detail finer than the quad grid: a multi-resolution encoding of the hit point
        # that only the texture branch reads (opacity, and so the geometry and the tracer's
        # stopping rule, stays on the corner features).
        self.texture_levels = cfg.texture_layout(n)
        lv = self.texture_levels
        # (None when off, so that runs saved before it existed load unchanged)
        self.fine = nn.Parameter(torch.empty(lv.rows, lv.features).uniform_(-1e-4, 1e-4)) if lv else None
        tex_in = cfg.feature_dim + (lv.dim if lv else 0)
        self.opacity_mlp = MLP([cfg.feature_dim, cfg.hidden, 1],
                               out_bias=math.log(cfg.init_opacity / (1 - cfg.init_opacity)))
        self.texture_mlp = MLP([tex_in, cfg.hidden, TEXTURE_DIM])
        self.colour_mlp = ColourMLP(TEXTURE_DIM, cfg.colour_hidden, cfg.colour_layers)
        outer = space.outer_cube() if cfg.sky > 0 else None
        self.sky = Sky(outer[0], outer[1], cfg.sky, TEXTURE_DIM) if outer is not None else None
        # Set by training with camera-pose refinement: the texture encoding passes the gradient
        # of its points on to the rays (hit_fields), not only the table's.
        self.ray_gradients = False
        # The continuous model as it was when opacity froze (with frozen_table): the last stage
        # fine-tunes texture and colour for the binary model only, so it would drift otherwise.
        self.snap_texture_mlp = MLP([tex_in, cfg.hidden, TEXTURE_DIM]).requires_grad_(False)
        self.snap_colour_mlp = ColourMLP(TEXTURE_DIM, cfg.colour_hidden, cfg.colour_layers).requires_grad_(False)
        self.register_buffer("occupancy", torch.ones(n ** 3, dtype=torch.bool))
        # the quads the space can use (empty: all) and the cells whose vertices may move (empty: all)
        qm, df = (space.quad_mask(), space.deformable()) if cfg.shell_tubes else (None, None)
        self.register_buffer("quad_ok", torch.zeros(0, dtype=torch.bool) if qm is None else qm, persistent=False)
        self.register_buffer("fixed_cells", torch.zeros(0, dtype=torch.long) if df is None else (~df).nonzero()[:, 0],
                             persistent=False)
        # once opacity is frozen: the (sparser) grid that binary rendering searches, and the
        # quads it may hit there (empty: all; set_binary_occupancy)
        self.register_buffer("occupancy_binary", torch.zeros(0, dtype=torch.bool))
        self.register_buffer("quad_binary", torch.zeros(0, dtype=torch.bool))
        self.register_buffer("occ_value", torch.zeros(n ** 3))  # all cells searched until the first update
        self.register_buffer("frozen_table", torch.zeros(0, cfg.feature_dim))
        self.register_buffer("frozen_fine", torch.zeros(0, lv.features) if lv else None)
        self.register_buffer("carve", torch.zeros(0, dtype=torch.bool))
        self.sinks: dict[str, RowGrad] = {}  # row-sparse gradient buffers, set by the trainer

    def use_row_sparse_grads(self) -> dict[str, RowGrad]:
        """Route the gradients of ``table`` and ``offsets`` into row-sparse buffers (see
        functional/rowgrad); the optimiser reads them. Returns ``{name: RowGrad}``."""
        self.sinks = {"table": RowGrad(self.table), "offsets": RowGrad(self.offsets)}
        if self.texture_levels is not None:
            self.sinks["fine"] = RowGrad(self.fine)
        return self.sinks

    # ---------------------------------------------------------------- coordinates and fields
    def _apply(self, fn, recurse=True):
        out = super()._apply(fn, recurse)
        self.space.to(self.centre.device)  # the space's own tensors follow the model's device
        self.__dict__.pop("_curved", None)  # cached from the space (_curved_cells): rebuilt on use
        return out

    def to_grid(self, origins: torch.Tensor, dirs: torch.Tensor):
        """Box spaces only: world rays ``[R, 3]`` -> grid rays with the same ``t`` (world distance)."""
        seg = self.space.segments(origins, dirs)
        return seg.og, seg.dg

    def to_world(self, x_grid: torch.Tensor) -> torch.Tensor:
        """Grid points ``[..., 3]`` -> world points (the scene space's inverse warp)."""
        return self.space.to_world(x_grid)

    def trace_rays(self, origins: torch.Tensor, dirs: torch.Tensor, occ: torch.Tensor, near: float = 0.0,
                   stop: StopRule | None = None, binary: bool = False):
        """Every hit of world rays ``[R, 3]`` with the quads of occupied cells ``occ [G^3]``.

        The scene space turns each ray into grid segments (one, or chords in a contracted
        shell); their hits are concatenated per ray, which keeps them in depth order. With
        ``stop`` (:meth:`stop_rule`), each ray's hits end where it is settled (early ray
        termination, functional/early_stop).

        Returns: ``Hits`` with, per hit ``[M]``: ``qt`` triangle code, ``cell`` flat cell, ``seg``
        segment index, ``ray`` ray index, ``lin`` flat index into the ``[R, K]`` per-ray layout
        (ray-major, depth order); plus ``K``, the ``segments`` and ``overflow``. ``binary``: the
        search is the binary model's (``occ`` the binary grid or part of it): only its quads
        (``quad_binary``, see :meth:`set_binary_occupancy`) are hit.
        """
        seg = self.space.segments(origins, dirs, near)
        mask = self.quad_ok
        if binary and self.quad_binary.numel():
            mask = self.quad_binary & self.quad_ok if self.quad_ok.numel() else self.quad_binary
        cap = self.cfg.max_hits or 4 * self.res
        hint = self.__dict__.get("_cap_hint", 64)
        seg_ray = seg.ray if stop is not None and seg.ray.shape[0] != origins.shape[0] else None
        ph, over = quads.trace(seg.og, seg.dg, seg.tn, seg.tf, self.offsets, occ, self.res, cap,
                               macro=self._macro(occ), cap_hint=hint, stop=stop, seg_ray=seg_ray, packed=True,
                               quad_mask=mask, curved=self._curved_cells() if stop is not None and binary else None)
        # next time, rows a little wider than this batch's longest (rays are alike step to step)
        self.__dict__["_cap_hint"] = max(16, 2 * ph.width)
        # Hits are addressed by flat indices: index_select / index_copy on one dimension are far
        # cheaper on the CPU than 2-D advanced indexing.
        seg_h = ph.row
        R = origins.shape[0]
        if seg.ray.shape[0] == R:  # one segment per ray (box, NDC): rows are rays
            K, ray_h, pos = ph.width, seg_h, ph.pos
        else:
            ray_h = seg.ray.index_select(0, seg_h)
            counts = torch.bincount(ray_h, minlength=R)
            K = int(counts.max()) if ray_h.numel() else 0
            start = torch.cumsum(counts, 0) - counts
            pos = torch.arange(ray_h.shape[0], device=ray_h.device) - start.index_select(0, ray_h)
        return Hits(ph.qt, ph.cell, seg_h, ray_h, ray_h * K + pos, K, seg, over)

    def get_extra_state(self) -> dict:
        return {"patch": self.patch, "texel_filter": self.texel_filter}

    def set_extra_state(self, state: dict) -> None:
        self.set_patch(int(state["patch"]))
        # models saved before the filter existed were trained (and baked) reading one texel
        self.texel_filter = texel_filter_name(state.get("texel_filter", "nearest"))

    def set_patch(self, patch: int) -> None:
        """Texels per quad side from now on (the texture encoding keeps the layout it was
        built with: only where the features are read changes)."""
        if int(patch) < 2:
            raise ValueError(f"patch must be at least 2 texels per side, got {patch}")
        self.patch = int(patch)

    def stop_rule(self, continuous: bool, binary: bool, quantize: bool = False,
                  stop_T: float = 1e-4, min_alpha: float = 0.0) -> StopRule | None:
        """When a ray of :meth:`render` (same flags) is settled: the continuous model once its
        transmittance is below ``stop_T / 2`` (the renderer gives no colour to hits behind
        ``colour_eps``; half of it is a margin for float differences between the tracer's
        opacity and torch's), the binary one after its first hit with opacity above 0.5 + 1e-3
        (a margin the other way) -- its second while opacity trains with gradients, which the
        straight-through estimator passes to the first opaque hit from what lies behind it.
        Hits clearer than ``min_alpha`` are dropped (early_stop.StopRule). None when the
        opacity MLP is not the one-hidden-layer shape the tracer evaluates."""
        layers = self.opacity_mlp.layers
        if len(layers) != 2 or layers[1].out_features != 1:
            return None
        field = OpacityField(self.frozen_table if self.opacity_frozen else self.table, layers[0].weight,
                             layers[0].bias, layers[1].weight, layers[1].bias,
                             self.patch if quantize else 0)
        trains_opacity = torch.is_grad_enabled() and not self.opacity_frozen and layers[1].weight.requires_grad
        return StopRule(field, 0.5 * stop_T if continuous else 0.0, 0.5 + 1e-3 if binary else 1.0,
                        2 if trains_opacity else 1, min_alpha)

    def vertices(self) -> torch.Tensor:
        """``[N^3, 3]`` vertex positions in grid units (differentiable in the offsets)."""
        return quads.vertex_positions(self.offsets, self.cell_centres)

    def vertices_of(self, cells: torch.Tensor) -> torch.Tensor:
        """Vertex positions ``[..., 3]`` of flat cells ``cells [...]`` (differentiable, row-sparse)."""
        off = gather_rows(self.offsets, cells.reshape(-1), self.sinks.get("offsets"))
        centre = quads.unflatten_index(cells.reshape(-1), self.res).to(off.dtype) + 0.5
        return quads.vertex_positions(off, centre).reshape(*cells.shape, 3)

    @property
    def opacity_frozen(self) -> bool:
        return self.frozen_table.shape[0] > 0

    def freeze_opacity(self) -> None:
        """Snapshot the table for the opacity branch: geometry is fixed from now on."""
        self.frozen_table = self.table.detach().clone()
        if self.texture_levels is not None:
            self.frozen_fine = self.fine.detach().clone()
        self.snap_texture_mlp.load_state_dict(self.texture_mlp.state_dict())
        self.snap_colour_mlp.load_state_dict(self.colour_mlp.state_dict())
        self.offsets.requires_grad_(False)
        for p in self.opacity_mlp.parameters():
            p.requires_grad_(False)

    def features(self, cell: torch.Tensor, frac: torch.Tensor, table: torch.Tensor | None = None):
        """``[M, F]`` interpolated features at ``frac [M, 3]`` inside cells ``cell [M, 3]``."""
        if table is None:
            return hashgrid.interpolate(self.table, cell, frac, self.res, self.sinks.get("table"))
        return hashgrid.interpolate(table, cell, frac, self.res)

    def alpha_at(self, cell: torch.Tensor, frac: torch.Tensor, h: torch.Tensor | None = None):
        """``[M]`` opacity at points; reads the frozen table once opacity is frozen."""
        if self.opacity_frozen:
            h = self.features(cell, frac, self.frozen_table)
        elif h is None:
            h = self.features(cell, frac)
        return torch.sigmoid(self.opacity_mlp(h)[:, 0])

    def texture_input(self, h: torch.Tensor, pos: torch.Tensor | None, snap: bool = False) -> torch.Tensor:
        """What the texture MLP reads at points: corner features ``h [M, F]`` and, with a
        texture encoding, its value at grid points ``pos [M, 3]`` (``[M, F + L F']``); ``snap``:
        the encoding as it was when opacity froze (the continuous snapshot's)."""
        lv = self.texture_levels
        if lv is None:
            return h
        if pos is None:
            raise ValueError("this model's texture reads a multi-resolution encoding: pass the points (pos)")
        table = self.frozen_fine if snap and self.frozen_fine.numel() else self.fine
        sink = None if table is not self.fine else self.sinks.get("fine")
        enc = multires.encode(table, (pos if self.ray_gradients else pos.detach()) / self.res, lv, sink)
        return torch.cat([h, enc.to(h.dtype)], 1)

    def hit_texture(self, h: torch.Tensor, pos: torch.Tensor, tex, quantize: bool = False,
                    snap: bool = False, idx: torch.Tensor | None = None) -> torch.Tensor:
        """``[M, 8]`` texture features of hits as :meth:`hit_fields` gave them (``h``, ``pos``,
        ``tex``), of the hits ``idx`` only if given. With ``tex`` (quantised hits of a bilinear
        model) the blend of the four texels around each hit (:meth:`texel_texture`), else
        :meth:`texture_at` at ``pos``."""
        if idx is not None:
            h, pos = h.index_select(0, idx), pos.index_select(0, idx)
            tex = None if tex is None else tuple(x.index_select(0, idx) for x in tex)
        if tex is None:
            return self.texture_at(h, quantize, snap, pos)
        return self.texel_texture(*tex, snap=snap)

    def texel_texture(self, qt: torch.Tensor, b1: torch.Tensor, b2: torch.Tensor, snap: bool = False):
        """``[M, 8]`` bilinear texel features of hits ``qt, b1, b2 [M]`` (codes, barycentrics).

        The viewer's ``bilinear`` filter: the 8-bit features of the four texel centres around
        the hit (functional/quads.bilinear_texels), each weighted by its bilinear weight if it is
        occupied (binary opacity at the texel) and by 0 if not, the weights renormalised --
        so an empty texel, whose stored features are zeros, never darkens a surface's edge.
        The nearest texel is occupied for every hit the binary model shades; if none were, the
        nearest texel's own features are returned. Gradients reach all four texels' features."""
        M = qt.shape[0]
        ks, ls, w = quads.bilinear_texels(qt, b1, b2, self.patch)
        cijk, frac = quads.patch_point(qt.repeat_interleave(4), ks.reshape(-1), ls.reshape(-1), self.offsets,
                                       self.res)
        h4 = self.features(cijk, frac, self.frozen_table if snap else None)
        with torch.no_grad():
            occ = (self.alpha_at(cijk, frac, h4.detach()) > 0.5).reshape(M, 4)
            wo = w * occ
            none = wo.sum(1) <= 0
            if bool(none.any()):
                near = torch.nn.functional.one_hot(w.argmax(1), 4).to(w.dtype)
                wo = torch.where(none[:, None], near, wo)
            wo = wo / wo.sum(1, keepdim=True)
        f4 = self.texture_at(h4, True, snap, cijk.to(frac.dtype) + frac).reshape(M, 4, TEXTURE_DIM)
        return (wo[:, :, None].to(f4.dtype) * f4).sum(1)

    def texture_at(self, h: torch.Tensor, quantize: bool = False, snap: bool = False,
                   pos: torch.Tensor | None = None) -> torch.Tensor:
        """``[M, 8]`` texture features in [0, 1] at points with corner features ``h [M, F]`` and
        grid positions ``pos [M, 3]`` (needed with a texture encoding, see
        :meth:`texture_input`); ``snap``: the continuous snapshot's texture branch. ``quantize``
        rounds them to 8 bits with a straight-through gradient (what baking stores)."""
        mlp = self.snap_texture_mlp if snap else self.texture_mlp
        f = torch.sigmoid(mlp(self.texture_input(h, pos, snap)))
        if quantize:
            q = torch.round(f * 255)
            # the asset marks occupied texels with feat0.R >= 1, so feature 0 is stored >= 1/255
            q = torch.cat([q[:, :1].clamp(min=1), q[:, 1:]], dim=1)
            f = f + (q / 255 - f).detach()
        return f

    # ---------------------------------------------------------------- occupancy
    @torch.no_grad()
    def corner_alpha_max(self, chunk: int = 1 << 17) -> torch.Tensor:
        """``[N^3]`` max opacity over each cell's 8 corners (the corner features themselves).

        Deterministic and cheap: every corner is evaluated once ((N+1)^3 MLP calls) and a
        2x2x2 max-pool gives each cell its corners' max. Inside a cell the features are convex
        combinations of the corner features, so this tracks the cell's opacity closely.
        """
        m = self.res + 1
        dev = self.table.device
        table = self.frozen_table if self.opacity_frozen else self.table
        out = torch.empty(m ** 3, device=dev)
        for s in range(0, m ** 3, chunk):
            idx = torch.arange(s, min(s + chunk, m ** 3), device=dev)
            v = torch.stack([idx // (m * m), (idx // m) % m, idx % m], dim=-1)  # x slowest
            h = table[hashgrid.corner_slots(v, m, table.shape[0])]
            out[idx] = torch.sigmoid(self.opacity_mlp(h)[:, 0])
        g = out.reshape(1, 1, m, m, m)
        return torch.nn.functional.max_pool3d(g, kernel_size=2, stride=1).reshape(-1)

    @torch.no_grad()
    def update_occupancy(self, threshold: float, decay: float = 0.95, samples: int = 1,
                         fraction: float = 1.0, chunk: int = 1 << 18,
                         generator: torch.Generator | None = None, cap_at_mean: bool = False) -> float:
        """Refresh the occupancy grid from the current opacity field.

        Every cell's remembered value decays by ``decay`` and is raised to the max opacity at
        its 8 corners (:meth:`corner_alpha_max`) and, for a random ``fraction`` of the cells, at
        ``samples`` random points inside (a thin surface can cross a cell anywhere). A cell is
        searched when its value exceeds ``threshold`` and the coarse carve mask (if any) keeps
        it. With ``cap_at_mean`` the threshold is at most the mean value over the searchable
        cells (Instant-NGP's rule). Returns the occupied fraction.
        """
        n3 = self.res ** 3
        dev = self.table.device
        self.occ_value.mul_(decay)
        torch.maximum(self.occ_value, self.corner_alpha_max(), out=self.occ_value)
        if fraction >= 1.0:
            cells = torch.arange(n3, device=dev)
        else:
            k = max(1, int(fraction * n3))
            cells = torch.randint(0, n3, (k,), device=dev, generator=generator)
        if self.carve.numel():
            cells = cells[self.carve[cells]]
        for s in range(0, cells.shape[0], chunk):
            idx = cells[s:s + chunk]
            ijk = quads.unflatten_index(idx, self.res)
            best = torch.zeros(idx.shape[0], device=dev)
            for _ in range(samples):
                frac = torch.rand(idx.shape[0], 3, device=dev, generator=generator)
                best = torch.maximum(best, self.alpha_at(ijk, frac))
            self.occ_value[idx] = torch.maximum(self.occ_value[idx], best)
        # Instant-NGP's rule: the threshold never exceeds the mean (over the cells that can be
        # searched), so a field that starts clearer than it (a near-empty initialisation) is not
        # culled whole before it has learnt anything
        vals = self.occ_value[self.carve] if self.carve.numel() else self.occ_value
        if cap_at_mean and vals.numel():
            threshold = min(threshold, float(vals.mean()))
        occ = self.occ_value >= threshold
        if self.carve.numel():
            occ &= self.carve
        self.occupancy = occ
        return float(occ.float().mean())

    def _macro(self, occ: torch.Tensor) -> torch.Tensor:
        """Block occupancy of ``occ`` for the tracer, cached until ``occ`` changes."""
        key = (id(occ), occ._version, occ.data_ptr())
        cache = self.__dict__.setdefault("_macro_cache", {})
        if key not in cache:
            cache.clear()
            cache[key] = quads.macro_occupancy(occ, self.res, quads.macro_block(self.res))
        return cache[key]

    def set_binary_occupancy(self, threshold: float, whole_quads: bool = True, margin: float = 1e-3) -> float:
        """Fix the binary model's search grid: cells whose max opacity exceeds ``threshold``
        (binary hits need > 0.5; a lower threshold leaves a margin for sampling).

        ``whole_quads``: the binary model then sees whole quads, as the baked mesh shows them.
        The tracer finds a quad only inside searched cells, and a quad spans four: the part of
        a kept quad in a cell the grid had dropped was invisible to the model, yet drawn by the
        mesh (a real scene: 14 % of the sub-pixels of a training view differed). The quads
        touching the grid that can be opaque (:meth:`opaque_capable`, ``0.5 - margin``) become
        the binary model's quad set ``quad_binary``, and all four cells of each join the grid;
        other quads of the added cells are never hit (the tracer's quad mask). Returns the
        searched fraction."""
        occ = self.occ_value > threshold
        if self.carve.numel():
            occ &= self.carve
        if whole_quads:
            cand = quads.candidate_quads(occ, self.res)
            if self.quad_ok.numel():
                cand &= self.quad_ok
            ids = cand.nonzero()[:, 0]
            ids = ids[self.opaque_capable(ids, 0.5 - margin)]
            keep = torch.zeros_like(cand)
            keep[ids] = True
            self.quad_binary = keep
            occ = occ.clone()
            occ[quads.quad_corner_cells(ids, self.res).reshape(-1)] = True
        else:
            self.quad_binary = torch.zeros(0, dtype=torch.bool, device=occ.device)
        self.occupancy_binary = occ
        return float(occ.float().mean())

    @torch.no_grad()
    def opaque_capable(self, quad_ids: torch.Tensor, threshold: float = 0.5, chunk: int = 1 << 17,
                       patch: int | None = None) -> torch.Tensor:
        """``[Q]`` bool: quads ``quad_ids [Q]`` with a texel (``patch`` per side, default the
        model's; bake/textures' convention) whose opacity exceeds ``threshold`` -- the quads a
        binary ray can stop at."""
        p = int(patch or self.patch)
        m = max(1, p - 1)
        r = torch.arange(p, device=quad_ids.device, dtype=torch.float32) / m
        tt, ss = torch.meshgrid(r, r, indexing="ij")
        s0, t0 = ss.reshape(-1), tt.reshape(-1)
        pp = p * p
        out = torch.zeros(quad_ids.shape[0], dtype=torch.bool, device=quad_ids.device)
        step = max(1, chunk // pp)
        for a in range(0, quad_ids.shape[0], step):
            ids = quad_ids[a:a + step]
            corners = self.vertices_of(quads.quad_corner_cells(ids, self.res)).repeat_interleave(pp, 0)
            x = quads.quad_point(corners, s0.repeat(ids.shape[0]), t0.repeat(ids.shape[0]))
            cijk = x.floor().long().clamp(0, self.res - 1)
            alpha = self.alpha_at(cijk, (x - cijk).clamp(0, 1))
            out[a:a + step] = (alpha > threshold).reshape(-1, pp).any(1)
        return out

    def set_carve(self, mask: torch.Tensor) -> None:
        """Restrict the search for good to cells ``mask [N^3]`` (bool) -- the space a coarse
        model saw surfaces in. Everything else stays empty."""
        self.carve = mask.to(self.occupancy.device).bool()
        self.occupancy &= self.carve

    # ---------------------------------------------------------------- rendering
    def render(self, origins: torch.Tensor, dirs: torch.Tensor, background: torch.Tensor | None = None,
               *, continuous: bool = True, binary: bool = True, supersample: int = 1,
               quantize: bool = False, near: float = 0.0, colour_eps: float = 1e-4,
               early_stop: bool = False, terminate: bool = False, min_alpha: float = 0.0,
               grad_near: float = 0.0) -> dict:
        """Render rays.

        Args:
            origins, dirs: ``[R, 3]`` world rays, ``dirs`` of unit length. With ``supersample =
                s``, consecutive groups of ``s*s`` rays are the sub-samples of one pixel.
            background: ``[3]`` or ``[R / s^2, 3]`` colour behind the model (None: black).
            continuous: compute the continuous-opacity image.
            binary: compute the binary-opacity image (the shipped model). With ``supersample``
                > 1 or frozen opacity it averages the first-hit features of the sub-samples and
                runs the colour MLP once per pixel, exactly as the viewer does.
            quantize: evaluate features at the nearest texel of the quad's patch and round them
                to 8 bits, as the baked asset will (quantisation-aware finishing).
            near: minimum ray distance.
            colour_eps: continuous hits behind transmittance below this skip the colour MLPs.
            early_stop: without gradients, stop each ray once its colour is settled
                (models/windowed: the same images, several times faster on real scenes); only
                the colour, depth and coverage outputs are then returned.
            terminate: early ray termination in the trace (:meth:`stop_rule`): hits behind a
                ray's settling point are never found. The images and gradients differ from the
                full render by less than ``colour_eps`` (their weight); the per-hit outputs
                (``alpha``, ``hits``...) cover only the hits kept.
            min_alpha: with ``terminate``, hits clearer than this are not reported at all (a
                per-hit occupancy test; see functional/early_stop.StopRule.min_alpha).
            grad_near: world distance ``t0`` of the near-camera gradient scaling: the gradients
                of each hit's opacity and texture features are scaled by ``clamp((t / t0)^2, 0,
                1)``, ``t`` its distance from the ray's origin (functional/composite.
                scale_gradient); 0 = off. The images are unchanged.

        Returns: dict with ``rgb``, ``depth``, ``acc`` (continuous, ``[R, 3]``/``[R]``) and
        ``rgb_binary``, ``depth_binary``, ``acc_binary`` (per pixel), plus ``hits`` (number of
        ray-quad hits), ``alpha`` (``[M]`` opacity of all hits), ``hit_qt`` (``[M]`` triangle
        codes of the hits), ``overflow`` (rays cut at ``max_hits``) and, for the continuous
        model, ``hit_cell`` / ``hit_weight`` (``[M]`` flat cell and compositing weight of each hit).
        """
        if early_stop and not torch.is_grad_enabled():
            from heritage_nerf.models.windowed import render_windowed

            if continuous and binary:
                a = render_windowed(self, origins, dirs, background, continuous=True, binary=False, near=near,
                                    colour_eps=colour_eps, terminate=terminate, min_alpha=min_alpha)
                b = render_windowed(self, origins, dirs, background, continuous=False, binary=True,
                                    supersample=supersample, quantize=quantize, near=near, terminate=terminate)
                return {**a, **{k: v for k, v in b.items() if k.endswith("_binary")}}
            return render_windowed(self, origins, dirs, background, continuous=continuous, binary=binary,
                                   supersample=supersample, quantize=quantize, near=near, colour_eps=colour_eps,
                                   terminate=terminate, min_alpha=min_alpha)
        if self.opacity_frozen and continuous and binary:
            if supersample > 1:
                raise ValueError("render the continuous and the supersampled binary model separately")
            a = self.render(origins, dirs, background, continuous=True, binary=False, near=near,
                            colour_eps=colour_eps, terminate=terminate, min_alpha=min_alpha)
            b = self.render(origins, dirs, background, continuous=False, binary=True,
                            supersample=supersample, quantize=quantize, near=near, terminate=terminate,
                            min_alpha=min_alpha)
            return {**a, **{k: v for k, v in b.items() if k.endswith("_binary")}}
        # once opacity is frozen, "continuous" means the snapshot taken at that moment
        snap = self.opacity_frozen and continuous
        R = origins.shape[0]
        dev = origins.device
        occ = self.occupancy
        binary_only = binary and not continuous
        if binary_only and self.occupancy_binary.numel():
            occ = self.occupancy_binary
        rule = self.stop_rule(continuous, binary, quantize, colour_eps, min_alpha) if terminate else None
        hits = self.trace_rays(origins, dirs, occ, near, rule, binary=binary_only)
        lin, qt_h, cell_h, over = hits.lin, hits.qt, hits.cell, hits.overflow
        seg = hits.segments
        t_h, h, alpha_h, pos_h, tex_h = self.hit_fields(qt_h, cell_h, hits.seg, seg, origins, dirs, quantize,
                                                        snap, world=binary_only)
        near_scale = None
        if grad_near > 0 and torch.is_grad_enabled():
            near_scale = (t_h.detach() / grad_near).square().clamp(0.0, 1.0)
            alpha_h = comp.scale_gradient(alpha_h, near_scale)
        # Compositing runs on the packed hits, ray by ray (hits are ray-major, in depth order):
        # no padded [R, K] layout, whose width is the batch's longest ray.
        ray_h = hits.ray
        count = torch.bincount(ray_h, minlength=R)
        start = torch.cumsum(count, 0) - count
        out = {"hits": int(lin.shape[0]), "alpha": alpha_h, "overflow": over, "hit_qt": qt_h}

        need = torch.zeros(lin.shape[0], dtype=torch.bool, device=dev)
        if continuous:
            T, T_final = comp.transmittance_packed(alpha_h, start, count)
            w = T * alpha_h
            need |= T > colour_eps
            out["hit_cell"] = cell_h
            out["hit_weight"] = w.detach()
            out["hit_T"] = T.detach()
            if torch.is_grad_enabled():  # for losses on the weight distribution along rays
                out["hit_w"], out["hit_ray"], out["hit_pos"] = w, ray_h, pos_h.detach()
        if binary:
            ab = comp.binarize(alpha_h)
            Tb, Tb_final = comp.transmittance_packed(ab, start, count)
            wb = Tb * ab
            per_pixel = supersample > 1 or self.opacity_frozen
            if per_pixel or not torch.is_grad_enabled():
                need |= wb > 0.5  # the first opaque hit only
            else:
                need |= Tb > 0.5  # hits up to the first opaque one carry alpha gradients
        sel_idx = need.nonzero()[:, 0]
        ray_s = ray_h.index_select(0, sel_idx)
        dirs_s = dirs.index_select(0, ray_s)
        f = self.hit_texture(h, pos_h, tex_h, quantize, snap, idx=sel_idx)
        if near_scale is not None:
            f = comp.scale_gradient(f, near_scale.index_select(0, sel_idx)[:, None])
        colour_mlp = self.snap_colour_mlp if snap else self.colour_mlp
        per_ray = lambda v: v.new_zeros(R).index_add(0, ray_h, v)  # noqa: E731  [M] -> [R] sums

        if continuous:
            rgb_h = colour_mlp.rgb(f, dirs_s)
            bg_c = self.ray_background(origins, dirs, background, supersample, quantize, snap)[1]
            # only the selected hits carry a colour (the rest are behind colour_eps)
            out["rgb"] = comp.composite_packed(w.index_select(0, sel_idx), rgb_h, ray_s, T_final, bg_c)
            out["depth"] = per_ray(w * t_h)
            out["acc"] = 1 - T_final
        if binary:
            wb_s = wb.index_select(0, sel_idx)
            sky_f, bg_b = self.ray_background(origins, dirs, background, supersample, quantize)
            if per_pixel:
                out.update(self._pixel_shade(per_ray(wb), per_ray(wb * t_h), wb_s, f, ray_s, dirs, supersample,
                                             background, sky_f))
            else:
                if not continuous:
                    rgb_h = self.colour_mlp.rgb(f, dirs_s)
                out["rgb_binary"] = comp.composite_packed(wb_s, rgb_h, ray_s, Tb_final, bg_b)
                out["depth_binary"] = per_ray(wb * t_h)
                out["acc_binary"] = 1 - Tb_final
        return out

    def hit_fields(self, qt_h, cell_h, seg_h, seg, origins, dirs, quantize: bool, snap: bool,
                   world: bool = False):
        """At hits ``[M]`` (codes, cells, segment indices into ``seg``): world distance along the
        ray ``[M]``, features ``[M, F]``, opacity ``[M]`` and the grid point they were taken at
        ``[M, 3]`` -- the hit point, or its quad's nearest texel with ``quantize``; from the
        frozen table with ``snap``. ``world``: hits in curved cells are taken on the quads'
        world triangles (:meth:`_world_hits`) -- the binary model as the mesh shows it. Fifth:
        for :meth:`hit_texture`, ``(codes, b1, b2)`` ``[M]`` of quantised hits of a bilinear
        model (its texture reads four texels, not the point), else None."""
        t_s, b1, b2, frac = quads.hit_geometry(qt_h, cell_h, seg_h, seg.og, seg.dg, self.offsets, self.res,
                                               self.sinks.get("offsets"))
        t_h = self.space.hit_distance(seg, seg_h, t_s, origins, dirs)
        qt_grid = qt_h
        miss = None
        curved = self._curved_cells() if world else None
        if curved is not None and qt_h.numel():
            sel = curved.index_select(0, cell_h).nonzero()[:, 0]
            if sel.numel():
                qt_h, t_h, b1, b2, frac, miss = self._world_hits(sel, qt_h, cell_h, seg_h, seg, origins, dirs,
                                                                 t_h, b1, b2, frac)
        if quantize:
            cijk, frac = self._texel_points(qt_h, b1, b2)
        else:
            cijk = quads.unflatten_index(cell_h, self.res)
        h = self.features(cijk, frac, self.frozen_table if snap else None)
        alpha = self.alpha_at(cijk, frac, h)
        if miss is not None:
            alpha = torch.where(miss, torch.zeros_like(alpha), alpha)
        pos = cijk.to(frac.dtype) + frac.detach()
        tex = (qt_h, b1.detach(), b2.detach()) if quantize and self.texel_filter == "bilinear" else None
        if self.ray_gradients and not quantize and torch.is_grad_enabled() and seg.og.requires_grad:
            # the texture encoding's gradient with respect to the hit point goes to the rays
            # only (camera-pose refinement); the offsets learn from it no more than without
            fr = quads.hit_geometry(qt_grid, cell_h, seg_h, seg.og, seg.dg, self.offsets.detach(), self.res)[3]
            d = fr - fr.detach()
            pos = pos + torch.where(torch.isfinite(d), d, torch.zeros_like(d))
        return t_h, h, alpha, pos, tex

    def _curved_cells(self) -> torch.Tensor | None:
        """``[G^3]`` bool: cells where the warp is not affine (a contracted shell), cached."""
        key = "_curved"
        if key not in self.__dict__:
            mask = self.space.curved_cells()
            self.__dict__[key] = None if mask is None else mask.to(self.centre.device)
        return self.__dict__[key]

    def _world_hits(self, sel, qt_h, cell_h, seg_h, seg, origins, dirs, t_h, b1, b2, frac):
        """Hits ``sel`` in curved cells, recomputed on the quad's *world* triangles.

        A quad is flat in grid space; the mesh draws the flat world triangles between its
        vertices' world positions, which in a contracted shell are not the same surface (and
        the traced chord only follows the curved ray). The model takes the mesh's: the world
        ray against the two world triangles of the quad the grid trace found, the triangle it
        crosses, its distance and barycentrics (what the viewer's texture lookup reads); a ray
        that crosses neither is a miss there (opacity 0). Differentiable in the offsets."""
        q = qt_h.index_select(0, sel) // 2
        cells = quads.quad_corner_cells(q, self.res)  # [S, 4]: V00, V10, V11, V01
        corners = self.to_world(self.vertices_of(cells))
        ray = seg.ray.index_select(0, seg_h.index_select(0, sel))
        o, d = origins.index_select(0, ray), dirs.index_select(0, ray)
        v00, v10, v11, v01 = corners.unbind(1)
        ta, a1, a2 = quads.ray_triangle(o, d, v00, v10, v11)
        tb, c1, c2 = quads.ray_triangle(o, d, v00, v11, v01)
        eps = 1e-6
        in_a = torch.isfinite(ta) & (a1 >= -eps) & (a2 >= -eps) & (a1 + a2 <= 1 + eps)
        in_b = torch.isfinite(tb) & (c1 >= -eps) & (c2 >= -eps) & (c1 + c2 <= 1 + eps)
        was_b = (qt_h.index_select(0, sel) % 2) == 1
        use_b = in_b & (~in_a | was_b)
        tri = use_b.long()
        nt = torch.where(use_b, tb, ta)
        nt = torch.where(in_a | in_b, nt, t_h.index_select(0, sel))
        n1 = torch.where(use_b, c1, a1).clamp(0, 1)
        n2 = torch.where(use_b, c2, a2).clamp(0, 1)
        miss = torch.zeros(qt_h.shape[0], dtype=torch.bool, device=qt_h.device)
        miss[sel] = ~(in_a | in_b)
        qt_h = qt_h.index_copy(0, sel, 2 * q + tri)
        t_h = t_h.index_put((sel,), nt)
        b1 = b1.index_put((sel,), n1.detach())
        b2 = b2.index_put((sel,), n2.detach())
        x = o + nt.detach()[:, None] * d
        u = self.space.to_grid(x)
        cell = quads.unflatten_index(cell_h.index_select(0, sel), self.res).to(u.dtype)
        frac = frac.index_put((sel,), (u - cell).clamp(0, 1))
        return qt_h, t_h, b1, b2, frac, miss

    def ray_background(self, origins, dirs, background, supersample: int, quantize: bool, snap: bool = False):
        """What each ray ends on behind the grid: ``(sky features [R, 8] or None, colour)``, the
        colour ``[R, 3]`` (one per sub-ray) from the sky where the model has one (decoded by the
        colour MLP, the snapshot's with ``snap``), else ``background`` as given (``[3]``, per
        pixel ``[R / s^2, 3]`` repeated per sub-ray, or None)."""
        if self.sky is None:
            if background is not None and background.dim() == 2 and supersample > 1:
                background = background.repeat_interleave(supersample ** 2, 0)  # per pixel -> sub-ray
            return None, background
        f = self.sky.features(origins, dirs, quantize)
        return f, (self.snap_colour_mlp if snap else self.colour_mlp).rgb(f, dirs)

    def _pixel_shade(self, wb_r, wt_r, wb_s, f_s, ray_s, dirs, s: int, background, sky_f=None):
        """Viewer shading of binary hits: per pixel, average the first-hit features and view
        directions of its covered sub-samples, run the colour MLP once, blend with the background
        by coverage (``rgb = cov * MLP(f, d) + (1 - cov) * bg``).

        ``wb_r, wt_r [R]``: per sub-ray sums of the binary compositing weights and of weight times
        distance; ``wb_s, f_s, ray_s`` the weight, texture features ``[M, 8]`` and ray of the hits
        that carry features (the others weigh 0). ``sky_f [R, 8]``: the sky's features, on which
        every sub-ray the mesh does not cover ends (an opaque surface like any quad: the
        background is then never seen); ``acc_binary`` and depth stay the mesh's."""
        R = wb_r.shape[0]
        ss = s * s
        cov_r = wb_r.clamp(0, 1)  # [R] 1 where the sub-ray hits something opaque
        # [R, 8] first-hit features: summed from the packed hits (wb_s is 1 at the first opaque)
        f_r = f_s.new_zeros(R, f_s.shape[1]).index_add(0, ray_s, wb_s[:, None] * f_s)
        P = R // ss
        if sky_f is not None:
            mesh_cov = cov_r.reshape(P, ss).sum(1) / ss
            f_r = f_r + (1 - cov_r)[:, None] * sky_f
            cov_r = torch.ones_like(cov_r)
        cov_n = cov_r.reshape(P, ss).sum(1)
        f_sum = f_r.reshape(P, ss, -1).sum(1)
        d_sum = (cov_r[:, None] * dirs).reshape(P, ss, 3).sum(1)
        hit = cov_n > 0.5
        f_avg = f_sum[hit] / cov_n[hit, None]
        d_avg = d_sum[hit] / d_sum[hit].norm(dim=-1, keepdim=True).clamp(min=1e-12)
        rgb_hit = self.colour_mlp.rgb(f_avg, d_avg)
        cov = cov_n / ss
        rgb = torch.zeros(P, 3, device=wb_r.device, dtype=rgb_hit.dtype).index_put((hit.nonzero()[:, 0],), rgb_hit)
        rgb = cov[:, None] * rgb
        if background is not None and sky_f is None:
            rgb = rgb + (1 - cov)[:, None] * background
        if sky_f is not None:
            cov, cov_n = mesh_cov, wb_r.clamp(0, 1).reshape(P, ss).sum(1)
        depth_r = wt_r.reshape(P, ss).sum(1) / cov_n.clamp(min=1)
        return {"rgb_binary": rgb, "acc_binary": cov, "depth_binary": depth_r}

    def _texel_points(self, qt_h, b1, b2):
        """Cell and in-cell position of the nearest texel centre of each hit's quad patch."""
        return quads.texel_point(qt_h, b1, b2, self.offsets, self.res, self.patch)


TEXEL_FILTERS = ("bilinear", "nearest")


def texel_filter_name(name: str) -> str:
    """``name`` if it is one of :data:`TEXEL_FILTERS`; else a ValueError that lists them."""
    if name not in TEXEL_FILTERS:
        raise ValueError(f"texel_filter must be one of {', '.join(TEXEL_FILTERS)}, got {name!r}")
    return name


@dataclass
class Hits:
    """Ray-quad hits of a batch of world rays (see :meth:`FeatureMesh.trace_rays`)."""

    qt: torch.Tensor
    cell: torch.Tensor
    seg: torch.Tensor
    ray: torch.Tensor
    lin: torch.Tensor
    K: int
    segments: object
    overflow: int
