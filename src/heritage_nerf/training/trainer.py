"""The training loop: stages, ray batches, losses, occupancy, checkpoints, events.

Stages (by fraction ``p`` of the schedule, steps or wall-clock, whichever is further along):

0. ``p < carve_end``: a coarse model of the same kind finds where surfaces can be
   (training/carve.py); the fine model then searches only there;
1. ``p < stage1_end``: continuous opacity, RGB loss (+ depth, offsets, sparsity);
2. ``p < stage2_end``: continuous and binary (straight-through) losses summed,
   ``L_c + w L_b`` with ``w`` rising linearly 0 -> 1, on 2x2-supersampled pixels: the binary
   image is shaded per pixel as the viewer does, so partial coverage at silhouettes is learnt
   as coverage, not as opaque blended colour;
3. the rest: opacity frozen (geometry fixed), the binary model alone fine-tuned with 2x2
   supersampling and, if enabled, at the baked texel resolution with 8-bit features.
"""

from __future__ import annotations

import math
import time

import torch

from heritage_nerf.functional import losses, quads
from heritage_nerf.functional.rays import camera_rays, subpixel_offsets
from heritage_nerf.functional.rowgrad import gather_rows
from heritage_nerf.models.appearance import Appearance
from heritage_nerf.models.feature_mesh import FeatureMesh
from heritage_nerf.models.poses import PoseOffsets
from heritage_nerf.models.space import space_for_scene
from heritage_nerf.training import carve, texels
from heritage_nerf.training import events as ev
from heritage_nerf.training.config import TrainConfig
from heritage_nerf.training.optim import RowSparseAdam

STAGE_NAMES = {0: "coarse carving", 1: "continuous opacity", 2: "continuous + binary",
               3: "binary, opacity frozen, supersampled"}


def build_model(scene, cfg: TrainConfig, device) -> FeatureMesh:
    """A fresh model in the scene space that fits the scene's kind (models/space)."""
    return FeatureMesh(cfg.model, space=space_for_scene(scene, cfg.model)).to(device)


class Trainer:
    """Trains a :class:`FeatureMesh` on a scene; ``run()`` returns when the schedule is done.

    Args:
        scene: the training :class:`~heritage_nerf.data.scene.Scene`.
        cfg: the run's configuration.
        device: torch device.
        sink: callable receiving :mod:`~heritage_nerf.training.events` events.
        save: ``save(trainer)`` writes a checkpoint (called periodically, at the end, on Ctrl-C).
        holdout: a :class:`~heritage_nerf.data.scene.Scene` of views never trained on (None: no
            held-out PSNR at the stage ends).
    """

    def __init__(self, scene, cfg: TrainConfig, device="cpu", sink=ev.null_sink, save=None, holdout=None):
        self.cfg = cfg
        self.device = torch.device(device)
        self.sink = sink
        self.save = save
        torch.manual_seed(cfg.seed)
        self.gen = torch.Generator(self.device).manual_seed(cfg.seed)
        self.model = build_model(scene, cfg, self.device)
        self.kind = scene.kind
        dev = self.device
        self.images = scene.images.to(dev)
        self.c2w = scene.c2w.to(dev).float()
        self.intr = scene.intrinsics.to(dev).float()
        self.dist = None if scene.distortion is None else scene.distortion.to(dev).float()
        self.depths = None if scene.depths is None else scene.depths.to(dev)
        # per-pixel confidence of the depth (sparse SfM points: from their reprojection error)
        dw = getattr(scene, "depth_weights", None)
        self.depth_weights = None if self.depths is None or dw is None else dw.to(dev)
        # With an alpha mask, train over random backgrounds: fog in empty space can no longer
        # pass for the background colour, so opacity must really go to zero there.
        self.masks = None if scene.masks is None or scene.background is None else scene.masks.to(dev)
        self.fixed_bg = None if scene.background is None else scene.background.to(dev).float()
        # Real scenes: a learned constant background behind the cube (shipped with the asset).
        self.bg_logit = torch.nn.Parameter(torch.zeros(3, device=dev))
        # Photos of a real scene: a per-image colour correction absorbs exposure differences.
        self.appearance = None
        if cfg.appearance and scene.background is None:
            self.appearance = Appearance(scene.num_images).to(dev)
        # Photos of a real scene: each camera's pose refined (models/poses), if asked for.
        self.poses = None
        if cfg.pose_refine and scene.background is None:
            self.poses = PoseOffsets(scene.num_images, float(scene.cube()[1])).to(dev)
            self.model.ray_gradients = True
        self.sparse_opt, self.opt = self._optimizers(self.model)
        self.coarse = None  # the carving stage's model, while it lasts
        self.weight_max = None
        self._scene_size = (scene.width, scene.height)
        self._cube_half = float(scene.cube()[1])  # lengths in "half-sizes of the training cube"
        if cfg.frustum_cull:
            self._cull_unseen(self.model)
        if cfg.carve_resolution > 0 and cfg.carve_steps > 0:
            self.coarse = carve.make_coarse(self.model, cfg, cfg.carve_resolution)
            if cfg.frustum_cull:
                self._cull_unseen(self.coarse)
            self.coarse_opts = self._optimizers(self.coarse)
            self.weight_max = carve.WeightMax(self.coarse.res, dev)
        self.recent = None  # while opacity trains: decaying max weight per cell (weight_cull)
        self.recent_since = 0
        self.seen = None  # stage 1: per fine cell, the most weight any training ray gave it
        self.step = 0
        self.elapsed = 0.0
        self.stage = -1
        self.n_rays = cfg.min_rays
        self.occupied = 1.0
        self.holdout = holdout if holdout is not None and holdout.num_images > 0 and cfg.holdout_views > 0 else None
        self.untimed = 0.0  # seconds of the current step spent on held-out evaluation
        self.stage3_start = None  # (held-out binary PSNR, model state) when the last stage began
        self.kept = None  # set when that model shipped instead of the last stage's (keep_better_model)
        self.held_out: list[dict] = []

    def _cull_unseen(self, model: FeatureMesh) -> None:
        """Cells no training camera sees leave the search for good (``frustum_cull``)."""
        cfg = self.cfg
        w, h = self._scene_size
        near = cfg.cull_near * self._cube_half
        mask = carve.frustum_mask(model.space, self.c2w, self.intr, w, h, near, cfg.cull_margin * max(w, h))
        if cfg.free_before_object >= 0:
            mask &= ~carve.free_before_object(model.space, self.c2w, self.intr, w, h,
                                              cfg.free_before_object * self._cube_half,
                                              distortion=self.dist)
        centres = self.c2w[:, :3, 3]
        radius = torch.full((centres.shape[0],), cfg.camera_clearance * self._cube_half, device=self.device)
        dist = model.space.object_distance(centres) if cfg.camera_clearance_object > 0 else None
        if dist is not None:
            radius = torch.maximum(radius, cfg.camera_clearance_object * dist)
        if bool((radius > 0).any()):
            mask &= ~carve.near_cameras(model.space, centres, radius)
        model.set_carve(mask & model.carve if model.carve.numel() else mask)
        model.occ_value[~mask] = 0

    def _weight_cull(self, model: FeatureMesh, out: dict) -> None:
        """Track the weight training rays give each cell; cull the cells that lost it."""
        cfg = self.cfg
        if self.recent is None or self.recent.res != model.res:
            self.recent, self.recent_since = carve.DecayingWeight(model.res, self.device), self.step
        self.recent.add(out["hit_cell"], out["hit_weight"])
        age = self.step - self.recent_since
        if age % cfg.weight_cull_every or age < cfg.weight_cull_after:
            return
        keep = carve.carve_mask(self.recent.value, model.res, model.res, cfg.weight_cull)
        model.set_carve(keep & model.carve if model.carve.numel() else keep)
        self.occupied = float(model.occupancy.float().mean())
        self.recent.decay(cfg.weight_cull_decay)

    @staticmethod
    def _distortion(m: FeatureMesh, out: dict) -> torch.Tensor:
        """Distortion loss of the continuous hits, distances in grid space / grid size."""
        ray, pos = out["hit_ray"], out["hit_pos"]
        if not ray.numel():
            return out["hit_w"].sum() * 0
        first = torch.ones_like(ray, dtype=torch.bool)
        first[1:] = ray[1:] != ray[:-1]
        start = torch.cummax(torch.where(first, torch.arange(ray.shape[0], device=ray.device), 0), 0).values
        s = (pos - pos.index_select(0, start)).norm(dim=-1) / m.res
        return losses.distortion_loss(out["hit_w"], s, ray, out["rgb"].shape[0])

    def _optimizers(self, model: FeatureMesh):
        cfg = self.cfg
        sinks = model.use_row_sparse_grads()
        groups = [(model.table, sinks["table"], cfg.lr_table), (model.offsets, sinks["offsets"], cfg.lr_offsets)]
        if "fine" in sinks:
            groups.append((model.fine, sinks["fine"], cfg.lr_fine))
        sparse = RowSparseAdam(groups)
        mlp = [*model.opacity_mlp.parameters(), *model.texture_mlp.parameters(),
               *model.colour_mlp.parameters(), self.bg_logit,
               *(model.sky.parameters() if model.sky is not None else ())]
        groups = [{"params": mlp, "lr": cfg.lr_mlp, "base_lr": cfg.lr_mlp}]
        if self.appearance is not None:
            groups.append({"params": list(self.appearance.parameters()), "lr": cfg.lr_appearance,
                           "base_lr": cfg.lr_appearance})
        if self.poses is not None and model is self.model:  # not while carving (a coarse grid)
            groups.append({"params": list(self.poses.parameters()), "lr": cfg.lr_pose, "base_lr": cfg.lr_pose})
        return sparse, torch.optim.Adam(groups, betas=(0.9, 0.99), eps=1e-15)

    # ------------------------------------------------------------------ schedule
    @property
    def background(self) -> torch.Tensor:
        return self.fixed_bg if self.fixed_bg is not None else torch.sigmoid(self.bg_logit).detach()

    def fraction(self) -> float:
        f = self.step / max(1, self.cfg.steps)
        if self.cfg.minutes:
            f = max(f, self.elapsed / (60.0 * self.cfg.minutes))
        return min(1.0, f)

    def stage_for(self, f: float) -> int:
        if self.coarse is not None and f < self.cfg.carve_max_fraction and self.step < self.cfg.carve_steps:
            return 0
        return 1 if f < self.cfg.stage1_end else (2 if f < self.cfg.stage2_end else 3)

    def done(self) -> bool:
        return self.fraction() >= 1.0

    def _enter_stage(self, stage: int) -> None:
        if self.stage >= 1 and stage > self.stage:
            self.evaluate_held_out(self.stage)
        if stage >= 1 and self.coarse is not None:
            self._finish_carving()
        if stage == 1 and self.cfg.recarve_threshold > 0:
            self.seen = carve.WeightMax(self.model.res, self.device)
        if stage >= 2 and self.seen is not None:
            self._recarve()
        if stage == 3 and not self.model.opacity_frozen:
            self.model.freeze_opacity()
            # Opacity is final: refresh the grid thoroughly once, at the binary threshold.
            self.model.occ_value.zero_()
            self.model.update_occupancy(self.cfg.occ_threshold, decay=0.0, samples=8, generator=self.gen)
            self.occupied = self.model.set_binary_occupancy(self.cfg.occ_threshold_binary)
            if self.cfg.patch_from_photos:
                self._choose_patch()
            if self.cfg.keep_better_model and self.holdout is not None:
                state = {k: v.detach().clone() for k, v in self.model.state_dict().items() if torch.is_tensor(v)}
                self.stage3_start = (self._binary_held_out(), state)
        self.stage = stage
        self.sink(ev.StageChanged(stage, self.step, STAGE_NAMES[stage]))

    @torch.no_grad()
    def _held_out_psnrs(self) -> tuple[list[float], list[float], float]:
        """PSNRs of the continuous (while opacity trains) and binary models on the first
        ``holdout_views`` held-out views -- once opacity is frozen the binary model as the asset
        shows it (nearest texel, 8 bits with ``quantize_final``) -- and the seconds it took (not
        training time: added to ``untimed``)."""
        from heritage_nerf.models.views import render_view, scene_camera

        t0 = time.monotonic()
        cfg, sc = self.cfg, self.holdout
        bg = sc.background.to(self.device) if sc.background is not None else self.background
        frozen = self.model.opacity_frozen
        cont, binary = [], []
        for i in range(min(cfg.holdout_views, sc.num_images)):
            out = render_view(self.model, scene_camera(sc, i), bg, binary=True, continuous=not frozen,
                              supersample=cfg.supersample, quantize=frozen and cfg.quantize_final,
                              colour_eps=cfg.stop_transmittance, min_alpha=cfg.min_hit_alpha)
            gt = sc.images[i]
            if not frozen:
                cont.append(_psnr(out["rgb"], gt))
            binary.append(_psnr(out["rgb_binary"], gt))
        dt = time.monotonic() - t0
        self.untimed += dt
        return cont, binary, dt

    def _binary_held_out(self) -> float:
        """Mean held-out PSNR of the frozen binary model as the asset shows it."""
        binary = self._held_out_psnrs()[1]
        return sum(binary) / len(binary)

    def _choose_patch(self) -> None:
        """Texels per quad side for the last stage and the asset, from the photos (training/texels)."""
        from heritage_nerf.models.views import Camera

        cfg = self.cfg
        w, h = self._scene_size
        cams = [Camera(self.c2w[i], self.intr[i], w, h, None if self.dist is None else self.dist[i])
                for i in range(self.c2w.shape[0])]
        choice = texels.choose_patch(self.model, cams, cfg.model.patch, max(cfg.max_patch, cfg.model.patch),
                                     cfg.asset_mb)
        if choice.patch != self.model.patch:
            self.model.set_patch(choice.patch)
            # which quads can be opaque is read at the texels: the binary quad set follows them
            self.occupied = self.model.set_binary_occupancy(cfg.occ_threshold_binary)
        self.sink(ev.PatchChosen(self.step, choice.patch, choice.side_px, choice.quads, choice.asset_mb,
                                 choice.limit, choice.seconds))

    @torch.no_grad()
    def evaluate_held_out(self, stage: int) -> dict | None:
        """Mean PSNR of the continuous and binary models on the first ``holdout_views`` held-out
        views, emitted as a ``HeldOut`` event (``stage``: the stage that just ended)."""
        if self.holdout is None:
            return None
        cont, binary, dt = self._held_out_psnrs()
        n = len(binary)
        rec = {"step": self.step, "stage": stage, "elapsed": self.elapsed,
               "continuous": sum(cont) / len(cont) if cont else None, "binary": sum(binary) / len(binary),
               "views": n, "seconds": dt}
        self.held_out.append(rec)
        self.sink(ev.HeldOut(**rec))
        return rec

    def _finish_carving(self) -> None:
        cfg = self.cfg
        mask = carve.carve_mask(self.weight_max.value, self.weight_max.res, self.model.res,
                                cfg.carve_threshold)
        carve.warm_start(self.model, self.coarse)
        self.model.set_carve(mask & self.model.carve if self.model.carve.numel() else mask)
        self.model.occ_value.zero_()
        self.occupied = self.model.update_occupancy(cfg.occ_threshold, 0.0, generator=self.gen, cap_at_mean=True)
        self.coarse = self.coarse_opts = self.weight_max = None
        self.n_rays = self.cfg.min_rays

    def _recarve(self) -> None:
        """Search only cells some stage-1 training ray gave weight (see ``recarve_threshold``)."""
        m = self.model
        mask = carve.carve_mask(self.seen.value, m.res, m.res, self.cfg.recarve_threshold)
        m.set_carve(mask & m.carve if m.carve.numel() else mask)
        self.occupied = float(m.occupancy.float().mean())
        self.seen = None

    # ------------------------------------------------------------------ one step
    def _sample(self, n_pix: int, s: int, random_bg: bool = True):
        """Random pixels of random training images -> rays (``s*s`` sub-rays each), targets,
        per-ray distances from depth maps (or None; sub-rays share their pixel's z-depth, 0 where
        unknown), per-pixel backgrounds (or None: the scene's own, also when ``random_bg`` is off),
        the image index of each pixel ``[n_pix]`` and per-ray depth weights (or None: 1)."""
        dev = self.device
        n_img, h, w = self.images.shape[:3]
        img = torch.randint(0, n_img, (n_pix,), device=dev, generator=self.gen)
        img_pix = img
        px = torch.randint(0, w, (n_pix,), device=dev, generator=self.gen)
        py = torch.randint(0, h, (n_pix,), device=dev, generator=self.gen)
        target = self.images[img, py, px]
        bg = None
        if self.masks is not None and random_bg:
            bg = torch.rand(n_pix, 3, device=dev, generator=self.gen)
            target = target + (1 - self.masks[img, py, px])[:, None] * (bg - self.fixed_bg)
        base = torch.stack([px, py], -1).float()
        z = None if self.depths is None else self.depths[img, py, px]
        zw = None if self.depth_weights is None else self.depth_weights[img, py, px]
        if s == 1:  # jitter inside the pixel: the target is the pixel's area average
            uv = base + torch.rand(n_pix, 2, device=dev, generator=self.gen)
        else:
            uv = (base[:, None, :] + subpixel_offsets(s, dev)[None]).reshape(-1, 2)
            img = img.repeat_interleave(s * s)
            z = None if z is None else z.repeat_interleave(s * s)  # each sub-ray: its pixel's depth
            zw = None if zw is None else zw.repeat_interleave(s * s)
        dist = None if self.dist is None else self.dist[img]
        o, d = camera_rays(self.c2w[img], self.intr[img], uv, dist)
        depth = None
        if z is not None:
            forward = -self.c2w[img, :3, 2]
            depth = z / (d * forward).sum(-1).clamp(min=1e-6)  # z-depth -> distance along the ray
        return o, d, target, depth, bg, img_pix, zw

    def train_step(self) -> dict:
        cfg, m = self.cfg, self.model
        f = self.fraction()
        stage = self.stage_for(f)
        if stage != self.stage:
            self._enter_stage(stage)
        if stage == 0:
            m = self.coarse
            sparse_opt, opt = self.coarse_opts
        else:
            sparse_opt, opt = self.sparse_opt, self.opt
        s = cfg.supersample if stage == 3 or (stage == 2 and cfg.supersample_joint) else 1
        n_pix = max(1, self.n_rays // (s * s))
        # Random backgrounds keep opacity honest (a white wall cannot pass for empty space); once
        # opacity is frozen they only teach edge colours to blend with a mid-grey average, so the
        # last stage fits the background the asset is shown on.
        random_bg = stage < 3 or cfg.random_background_binary
        o, d, target, depth, bg, img, depth_w = self._sample(n_pix, s, random_bg=random_bg)
        if self.poses is not None:  # refined while opacity trains; the last stage keeps them as they are
            with torch.set_grad_enabled(stage in (1, 2)):
                o, d = self.poses(o, d, img if s == 1 else img.repeat_interleave(s * s))
        if bg is None:
            bg = self.fixed_bg if self.fixed_bg is not None else torch.sigmoid(self.bg_logit)
        out = m.render(o, d, bg, continuous=stage < 3, binary=stage >= 2,
                       supersample=s, quantize=stage == 3 and cfg.quantize_final, terminate=cfg.terminate_rays,
                       min_alpha=cfg.min_hit_alpha, colour_eps=cfg.stop_transmittance,
                       grad_near=cfg.near_gradient * self._cube_half)
        if self.appearance is not None:  # training only: each photo's own exposure
            if "rgb" in out:
                per_ray = img if out["rgb"].shape[0] == img.shape[0] else img.repeat_interleave(s * s)
                out["rgb"] = self.appearance(out["rgb"], per_ray)
            if "rgb_binary" in out:
                out["rgb_binary"] = self.appearance(out["rgb_binary"], img)
        loss = torch.zeros((), device=self.device)
        if stage == 0 and (self.step >= cfg.carve_steps // 2 or f > 0.5 * cfg.carve_max_fraction):
            # the second half of carving records where the compositing weight goes
            self.weight_max.add(out["hit_cell"], out["hit_weight"])
        if stage == 1 and self.seen is not None:
            self.seen.add(out["hit_cell"], out["hit_weight"])
        if stage <= 1 and cfg.weight_cull > 0:
            self._weight_cull(m, out)
        if stage <= 1:
            loss_main = losses.rgb_loss(out["rgb"], target)
            loss = loss_main
            if stage == 1 and cfg.binarize_from < 1 and cfg.binarize_weight > 0 and out["hits"]:
                w1 = (f / max(1e-9, cfg.stage1_end) - cfg.binarize_from) / max(1e-9, 1 - cfg.binarize_from)
                if w1 > 0:
                    ent = losses.binarization_loss(out["alpha"], out["hit_T"], out["rgb"].shape[0])
                    loss = loss + min(1.0, w1) * cfg.binarize_weight * ent
        elif stage == 2:
            # Joint training sums the two losses, the binary one phased in: the continuous
            # model stays a real model (reported by eval) while opacity learns to binarise.
            w = (f - cfg.stage1_end) / max(1e-9, cfg.stage2_end - cfg.stage1_end)
            loss_b = losses.rgb_loss(out["rgb_binary"], target)
            loss_main = loss_b
            target_c = target if s == 1 else target.repeat_interleave(s * s, 0)
            loss = losses.rgb_loss(out["rgb"], target_c) + w * loss_b
            if cfg.binarize_weight > 0 and out["hits"]:
                ent = losses.binarization_loss(out["alpha"], out["hit_T"], out["rgb"].shape[0])
                loss = loss + w * cfg.binarize_weight * ent
        else:
            loss_main = losses.rgb_loss(out["rgb_binary"], target)
            loss = loss_main
        extra = {}
        if self.appearance is not None and cfg.appearance_weight > 0:
            loss = loss + cfg.appearance_weight * self.appearance.penalty()
        if stage < 3:
            if depth is not None and cfg.depth_weight > 0:
                valid = depth > 0
                dl = losses.depth_loss(out["depth"], depth, valid, depth_w)
                extra["depth_rmse"] = float(dl.detach()) ** 0.5
                loss = loss + cfg.depth_weight * dl
                if stage == 2 and cfg.depth_weight_binary > 0:
                    # the binary depth is per pixel (its covered sub-rays' mean): so is its target
                    n = out["depth_binary"].shape[0]
                    d_px, v_px = depth.reshape(n, -1).mean(1), valid.reshape(n, -1).all(1)
                    w_px = None if depth_w is None else depth_w.reshape(n, -1).mean(1)
                    dl_b = losses.depth_loss(out["depth_binary"], d_px, v_px, w_px)
                    extra["depth_rmse_binary"] = float(dl_b.detach()) ** 0.5
                    loss = loss + w * cfg.depth_weight_binary * cfg.depth_weight * dl_b
            if cfg.distortion_weight > 0 and stage >= 1 and "hit_w" in out:
                # not while carving: see TrainConfig.distortion_weight
                loss = loss + cfg.distortion_weight * self._distortion(m, out)
            if cfg.sparsity_weight > 0:
                loss = loss + cfg.sparsity_weight * losses.sparsity_loss(out["alpha"])
            if cfg.offset_weight > 0 and out["hits"] and m.offsets.requires_grad:
                # the penalty on the offsets this batch used (a full-grid mean would touch every row)
                cells = quads.triangle_corner_cells(out["hit_qt"], m.res).reshape(-1)
                used = gather_rows(m.offsets, cells, m.sinks["offsets"])
                loss = loss + cfg.offset_weight * losses.offset_penalty(used)
        lr_scale = cfg.lr_final ** f
        for g in opt.param_groups:
            g["lr"] = g.get("base_lr", cfg.lr_mlp) * lr_scale
        sparse_opt.set_lr_scale(lr_scale)
        opt.zero_grad(set_to_none=True)
        if loss.requires_grad:
            loss.backward()
            if m.fixed_cells.numel() and "offsets" in m.sinks:  # cells whose vertex stays at its centre
                m.sinks["offsets"].grad.index_fill_(0, m.fixed_cells, 0.0)
            opt.step()
            sparse_opt.step()
        # keep the number of hits per step near the target
        hits = max(1, out["hits"])
        target = cfg.carve_hits_per_step if stage == 0 else cfg.hits_per_step
        ratio = target / hits
        self.n_rays = int(min(cfg.max_rays, max(cfg.min_rays, self.n_rays * min(2.0, max(0.5, ratio)))))
        every = cfg.occ_every // 2 if self.step < 4 * cfg.occ_every else cfg.occ_every
        if stage < 3 and self.step % every == 0:
            frac = 1.0 if m.res <= 64 else 0.25  # a random quarter of a big grid per update
            self.occupied = m.update_occupancy(cfg.occ_threshold, cfg.occ_decay, fraction=frac,
                                               generator=self.gen, cap_at_mean=True)
        self.step += 1
        mse = float(loss_main.detach())
        return {"loss": float(loss.detach()), "psnr": -10 * math.log10(max(mse, 1e-10)), "rays": o.shape[0],
                "extra": extra,
                "hits_per_ray": out["hits"] / max(1, o.shape[0]), "stage": stage}

    # ------------------------------------------------------------------ loop
    def run(self) -> dict:
        """Train until the schedule is done (or Ctrl-C, which saves a checkpoint and returns)."""
        cfg = self.cfg
        budget = 60.0 * cfg.minutes if cfg.minutes else None
        self.sink(ev.Started(cfg.steps, budget, self.step, self.images.shape[0], cfg.model.resolution,
                             str(self.device)))
        last_save = time.monotonic()
        stats: dict = {}
        interrupted = False
        t_prev = time.monotonic()
        try:
            while not self.done():
                stats = self.train_step()
                now = time.monotonic()
                self.elapsed += now - t_prev - self.untimed  # held-out evaluation is not training
                self.untimed = 0.0
                t_prev = now
                if self.step % cfg.log_every == 0 or self.done():
                    self._progress(stats)
                if self.save and now - last_save > 60.0 * cfg.checkpoint_minutes and not self.done():
                    self.save(self)
                    last_save = time.monotonic()
                    t_prev = last_save  # saving is not training time
        except KeyboardInterrupt:
            interrupted = True
        if self.stage == 3 or not interrupted:
            if not self.model.opacity_frozen and not interrupted:
                self._enter_stage(3)  # a run cut short by --steps still ships a finished model
            if not interrupted:
                last = self.evaluate_held_out(3)
                if last is not None and self.stage3_start is not None and last["binary"] < self.stage3_start[0]:
                    self.model.load_state_dict(self.stage3_start[1], strict=False)  # the patch stays
                    self.kept = {"kept_psnr": self.stage3_start[0], "last_psnr": last["binary"], "views": last["views"]}
                    self.sink(ev.ModelKept(self.step, **self.kept))
                self.stage3_start = None
                self.untimed = 0.0
        if self.save:
            self.save(self)
        self.sink(ev.Finished(self.step, self.elapsed, interrupted))
        return {"step": self.step, "elapsed": self.elapsed, "interrupted": interrupted, "kind": self.kind,
                "space": {**self.model.space.to_dict(), "res": self.model.res}, "kept": self.kept,
                "poses": None if self.poses is None else self.poses.summary(), **stats}

    def _progress(self, stats: dict) -> None:
        f = self.fraction()
        eta = self.elapsed * (1 - f) / f if f > 0 else float("nan")
        self.sink(ev.Progress(step=self.step, total_steps=self.cfg.steps, stage=stats.get("stage", self.stage),
                              fraction=f, elapsed=self.elapsed, eta=eta, loss=stats.get("loss", float("nan")),
                              psnr=stats.get("psnr", float("nan")), rays=stats.get("rays", 0),
                              hits_per_ray=stats.get("hits_per_ray", 0.0), occupancy=self.occupied,
                              extra=stats.get("extra", {})))

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        return {"model": self.model.state_dict(), "space": self.model.space.to_dict(),
                "appearance": None if self.appearance is None else self.appearance.state_dict(),
                "poses": None if self.poses is None else self.poses.state_dict(),
                "opt": self.opt.state_dict(),
                "sparse_opt": self.sparse_opt.state_dict(), "bg_logit": self.bg_logit.detach(),
                "step": self.step, "elapsed": self.elapsed, "stage": self.stage, "n_rays": self.n_rays,
                "seen": None if self.seen is None else self.seen.value,
                "rng": self.gen.get_state(), "torch_rng": torch.get_rng_state(),
                "coarse": None if self.coarse is None else {
                    "model": self.coarse.state_dict(), "opt": self.coarse_opts[1].state_dict(),
                    "sparse_opt": self.coarse_opts[0].state_dict(), "weight_max": self.weight_max.value}}

    def load_state_dict(self, sd: dict) -> None:
        if sd.get("coarse") is None:
            self.coarse = self.coarse_opts = self.weight_max = None
        elif self.coarse is not None:
            sd["coarse"]["model"].setdefault("_extra_state", {"patch": self.cfg.model.patch})
            self.coarse.load_state_dict(sd["coarse"]["model"])
            self.coarse_opts[1].load_state_dict(sd["coarse"]["opt"])
            self.coarse_opts[0].load_state_dict(sd["coarse"]["sparse_opt"])
            self.weight_max.value.copy_(sd["coarse"]["weight_max"])
        self.model.carve = sd["model"]["carve"].to(self.device)
        self.model.occupancy_binary = sd["model"]["occupancy_binary"].to(self.device)
        sd["model"].setdefault("quad_binary", torch.zeros(0, dtype=torch.bool))
        sd["model"].setdefault("_extra_state", {"patch": self.cfg.model.patch})
        self.model.quad_binary = sd["model"]["quad_binary"].to(self.device)
        frozen = sd["model"]["frozen_table"]
        if frozen.shape[0] > 0:
            self.model.freeze_opacity()
            self.model.frozen_table = frozen.to(self.device)
            if "frozen_fine" in sd["model"]:
                self.model.frozen_fine = sd["model"]["frozen_fine"].to(self.device)
        self.model.load_state_dict(sd["model"])
        self.opt.load_state_dict(sd["opt"])
        self.sparse_opt.load_state_dict(sd["sparse_opt"])
        with torch.no_grad():
            self.bg_logit.copy_(sd["bg_logit"])
        if self.appearance is not None and sd.get("appearance") is not None:
            self.appearance.load_state_dict(sd["appearance"])
        if self.poses is not None and sd.get("poses") is not None:
            self.poses.load_state_dict(sd["poses"])
        self.step, self.elapsed, self.stage = int(sd["step"]), float(sd["elapsed"]), int(sd["stage"])
        self.seen = None  # a run saved without it (or after stage 1) is not re-carved
        if sd.get("seen") is not None:
            self.seen = carve.WeightMax(self.model.res, self.device)
            self.seen.value.copy_(sd["seen"])
        self.n_rays = int(sd["n_rays"])
        self.gen.set_state(sd["rng"])
        torch.set_rng_state(sd["torch_rng"])
        self.occupied = float(self.model.occupancy.float().mean())


def _psnr(pred: torch.Tensor, gt: torch.Tensor) -> float:
    mse = float(((pred.clamp(0, 1).float() - gt.float()) ** 2).mean())
    return -10 * math.log10(max(mse, 1e-10))
