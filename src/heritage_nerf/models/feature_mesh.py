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
from heritage_nerf.functional import hashgrid, quads
from heritage_nerf.functional.rays import ray_box
from heritage_nerf.functional.rowgrad import RowGrad, gather_rows
from heritage_nerf.models.mlps import MLP, ColourMLP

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
    max_hits: int = 0
    """Hits kept per ray (nearest first); 0 = 4 N."""

    @property
    def slots(self) -> int:
        return self.table_size or (self.resolution + 1) ** 3


class FeatureMesh(nn.Module):
    """Grid of quads with learnable vertex offsets and hash-coded features.

    Args:
        cfg: the model shape.
        centre: ``[3]`` world centre of the training cube.
        half: half the cube's side (world units).
    """

    def __init__(self, cfg: ModelConfig, centre, half: float):
        super().__init__()
        self.cfg = cfg
        n = cfg.resolution
        self.res = n
        self.register_buffer("centre", torch.as_tensor(centre, dtype=torch.float32).reshape(3).clone())
        self.register_buffer("half_size", torch.tensor(float(half)))
        self.register_buffer("cell_centres", quads.cell_centres(n), persistent=False)
        self.offsets = nn.Parameter(torch.zeros(n ** 3, 3))
        self.table = nn.Parameter(torch.empty(cfg.slots, cfg.feature_dim).uniform_(-1e-4, 1e-4))
        self.opacity_mlp = MLP([cfg.feature_dim, cfg.hidden, 1],
                               out_bias=math.log(cfg.init_opacity / (1 - cfg.init_opacity)))
        self.texture_mlp = MLP([cfg.feature_dim, cfg.hidden, TEXTURE_DIM])
        self.colour_mlp = ColourMLP(TEXTURE_DIM, cfg.colour_hidden, cfg.colour_layers)
        self.register_buffer("occupancy", torch.ones(n ** 3, dtype=torch.bool))
        self.register_buffer("occ_value", torch.ones(n ** 3))
        self.register_buffer("frozen_table", torch.zeros(0, cfg.feature_dim))
        self.sinks: dict[str, RowGrad] = {}  # row-sparse gradient buffers, set by the trainer

    def use_row_sparse_grads(self) -> dict[str, RowGrad]:
        """Route the gradients of ``table`` and ``offsets`` into row-sparse buffers (see
        functional/rowgrad); the optimiser reads them. Returns ``{name: RowGrad}``."""
        self.sinks = {"table": RowGrad(self.table), "offsets": RowGrad(self.offsets)}
        return self.sinks

    # ---------------------------------------------------------------- coordinates and fields
    @property
    def scale(self) -> float:
        """Grid units per world unit."""
        return self.res / (2 * float(self.half_size))

    def to_grid(self, origins: torch.Tensor, dirs: torch.Tensor):
        """World rays ``[R, 3]`` -> grid-unit rays with the same ``t`` (world distance)."""
        lo = self.centre - self.half_size
        return (origins - lo) * self.scale, dirs * self.scale

    def to_world(self, x_grid: torch.Tensor) -> torch.Tensor:
        return x_grid / self.scale + (self.centre - self.half_size)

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

    def texture_at(self, h: torch.Tensor, quantize: bool = False) -> torch.Tensor:
        """``[M, 8]`` texture features in [0, 1]; ``quantize`` rounds them to 8 bits with a
        straight-through gradient (what baking stores)."""
        f = torch.sigmoid(self.texture_mlp(h))
        if quantize:
            f = f + (torch.round(f * 255) / 255 - f).detach()
        return f

    # ---------------------------------------------------------------- occupancy
    @torch.no_grad()
    def update_occupancy(self, threshold: float, decay: float = 0.95, samples: int = 1,
                         chunk: int = 1 << 18, generator: torch.Generator | None = None) -> float:
        """Refresh the occupancy grid from the current opacity field.

        Each cell's value becomes ``max(decay * old, max opacity at `samples` random points)``;
        a cell is searched when its value exceeds ``threshold``. Random points (not only the
        centre) matter: a thin surface can cross a cell anywhere. Returns the occupied fraction.
        """
        n3 = self.res ** 3
        dev = self.table.device
        for s in range(0, n3, chunk):
            idx = torch.arange(s, min(s + chunk, n3), device=dev)
            ijk = quads.unflatten_index(idx, self.res)
            best = torch.zeros(idx.shape[0], device=dev)
            for _ in range(samples):
                frac = torch.rand(idx.shape[0], 3, device=dev, generator=generator)
                best = torch.maximum(best, self.alpha_at(ijk, frac))
            self.occ_value[s:s + idx.shape[0]] = torch.maximum(self.occ_value[s:s + idx.shape[0]] * decay, best)
        self.occupancy = self.occ_value > threshold
        return float(self.occupancy.float().mean())

    # ---------------------------------------------------------------- rendering
    def render(self, origins: torch.Tensor, dirs: torch.Tensor, background: torch.Tensor | None = None,
               *, continuous: bool = True, binary: bool = True, supersample: int = 1,
               quantize: bool = False, near: float = 0.0, colour_eps: float = 1e-4) -> dict:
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

        Returns: dict with ``rgb``, ``depth``, ``acc`` (continuous, ``[R, 3]``/``[R]``) and
        ``rgb_binary``, ``depth_binary``, ``acc_binary`` (per pixel), plus ``hits`` (number of
        ray-quad hits), ``alpha`` (``[M]`` opacity of all hits), ``vertex_cells`` (flat cells of
        the vertices used) and ``overflow`` (rays cut at ``max_hits``).
        """
        R = origins.shape[0]
        dev = origins.device
        og, dg = self.to_grid(origins, dirs)
        n = self.res
        tn, tf = ray_box(og, dg, torch.zeros(3, device=dev), torch.full((3,), float(n), device=dev), near)
        cap = self.cfg.max_hits or 4 * n
        qt, cell, _, valid, over = quads.trace(og, dg, tn, tf, self.offsets, self.occupancy, n, cap)
        ri, ki = valid.nonzero(as_tuple=True)
        qt_h = qt[ri, ki]
        tri_cells = quads.triangle_corner_cells(qt_h, n)
        p = self.vertices_of(tri_cells)  # [M, 3, 3], differentiable
        t_h, b1, b2 = quads.ray_triangle(og[ri], dg[ri], p[:, 0], p[:, 1], p[:, 2])
        if quantize:
            cijk, frac = self._texel_points(qt_h, b1, b2)
        else:
            cijk = quads.unflatten_index(cell[ri, ki], n)
            x = og[ri] + t_h[:, None] * dg[ri]
            frac = (x - cijk).clamp(0, 1)
        h = self.features(cijk, frac)
        alpha_h = self.alpha_at(cijk, frac, h)
        K = valid.shape[1]
        alpha = torch.zeros(R, K, device=dev, dtype=alpha_h.dtype).index_put((ri, ki), alpha_h)
        tgrid = torch.zeros(R, K, device=dev, dtype=t_h.dtype).index_put((ri, ki), t_h)
        out = {"hits": int(ri.shape[0]), "alpha": alpha_h, "overflow": over,
               "vertex_cells": tri_cells.reshape(-1)}

        need = torch.zeros(R, K, dtype=torch.bool, device=dev)
        if continuous:
            T, T_final = comp.transmittance(alpha)
            w = T * alpha
            need |= valid & (T > colour_eps)
        if binary:
            ab = comp.binarize(alpha)
            Tb, Tb_final = comp.transmittance(ab)
            wb = Tb * ab
            per_pixel = supersample > 1 or self.opacity_frozen
            if per_pixel or not torch.is_grad_enabled():
                need |= valid & (wb > 0.5)  # the first opaque hit only
            else:
                need |= valid & (Tb > 0.5)  # hits up to the first opaque one carry alpha gradients
        sel = need[ri, ki]
        rs, ks = ri[sel], ki[sel]
        f = self.texture_at(h[sel], quantize)
        feats = torch.zeros(R, K, TEXTURE_DIM, device=dev, dtype=f.dtype).index_put((rs, ks), f)

        if continuous:
            rgb_h = self.colour_mlp.rgb(f, dirs[rs])
            colours = torch.zeros(R, K, 3, device=dev, dtype=f.dtype).index_put((rs, ks), rgb_h)
            out["rgb"] = comp.composite(w, colours, T_final, background)
            out["depth"] = (w * tgrid).sum(1)
            out["acc"] = 1 - T_final
        if binary:
            if per_pixel:
                out.update(self._pixel_shade(wb, feats, dirs, tgrid, supersample, background))
            else:
                if not continuous:
                    rgb_h = self.colour_mlp.rgb(f, dirs[rs])
                    colours = torch.zeros(R, K, 3, device=dev, dtype=f.dtype).index_put((rs, ks), rgb_h)
                out["rgb_binary"] = comp.composite(wb, colours, Tb_final, background)
                out["depth_binary"] = (wb * tgrid).sum(1)
                out["acc_binary"] = 1 - Tb_final
        return out

    def _pixel_shade(self, wb, feats, dirs, tgrid, s: int, background):
        """Viewer shading of binary hits: per pixel, average the first-hit features and view
        directions of its covered sub-samples, run the colour MLP once, blend with the background
        by coverage (``rgb = cov * MLP(f, d) + (1 - cov) * bg``)."""
        R = wb.shape[0]
        ss = s * s
        cov_r = wb.sum(1).clamp(0, 1)  # [R] 1 where the sub-ray hits something opaque
        f_r = (wb[..., None] * feats).sum(1)  # [R, 8] first-hit features
        P = R // ss
        cov_n = cov_r.reshape(P, ss).sum(1)
        f_sum = f_r.reshape(P, ss, -1).sum(1)
        d_sum = (cov_r[:, None] * dirs).reshape(P, ss, 3).sum(1)
        hit = cov_n > 0.5
        f_avg = f_sum[hit] / cov_n[hit, None]
        d_avg = d_sum[hit] / d_sum[hit].norm(dim=-1, keepdim=True).clamp(min=1e-12)
        rgb_hit = self.colour_mlp.rgb(f_avg, d_avg)
        cov = cov_n / ss
        rgb = torch.zeros(P, 3, device=wb.device, dtype=rgb_hit.dtype).index_put((hit.nonzero()[:, 0],), rgb_hit)
        rgb = cov[:, None] * rgb
        if background is not None:
            rgb = rgb + (1 - cov)[:, None] * background
        depth_r = (wb * tgrid).sum(1).reshape(P, ss).sum(1) / cov_n.clamp(min=1)
        return {"rgb_binary": rgb, "acc_binary": cov, "depth_binary": depth_r}

    def _texel_points(self, qt_h, b1, b2):
        """Cell and in-cell position of the nearest texel centre of each hit's quad patch."""
        n, m = self.res, self.cfg.patch - 1
        s, t = quads.quad_st(qt_h % 2, b1.detach(), b2.detach())
        s = torch.round(s.clamp(0, 1) * m) / m
        t = torch.round(t.clamp(0, 1) * m) / m
        with torch.no_grad():
            corners = self.vertices_of(quads.quad_corner_cells(qt_h // 2, n))
        x = quads.quad_point(corners, s, t)
        cijk = x.floor().long().clamp(0, n - 1)
        return cijk, (x - cijk).clamp(0, 1)
