"""Training configuration: typed dataclasses, named presets, JSON round trip."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import asdict, dataclass, field

from heritage_nerf.models.feature_mesh import ModelConfig


@dataclass
class TrainConfig:
    """Everything that decides a training run (saved as ``RUN_DIR/config.json``)."""

    model: ModelConfig = field(default_factory=ModelConfig)
    """Shape of the feature mesh."""
    steps: int = 20000
    """Optimiser steps for the whole schedule (the run ends at this or at ``minutes``)."""
    minutes: float | None = None
    """Wall-clock budget for the whole schedule; stages are placed by elapsed fraction."""
    hits_per_step: int = 1 << 17
    """Target ray-quad hits per step; the number of rays adapts to keep to it."""
    min_rays: int = 256
    """Fewest rays in a step (early, when every cell is still occupied)."""
    max_rays: int = 8192
    """Most rays in a step (late, when empty space is skipped)."""
    lr_table: float = 0.1
    """Adam learning rate of the feature table (high: a single-resolution table needs large
    feature moves for empty space to become transparent within tens of steps)."""
    lr_fine: float = 0.03
    """Adam learning rate of the texture encoding's table (model.texture_levels > 0). Fox, 5
    minutes: 0.01 (Instant-NGP's) 20.91 dB held out, 0.03 21.01 (and higher at every stage end)."""
    lr_offsets: float = 1e-3
    """Adam learning rate of the vertex offsets (grid units)."""
    lr_mlp: float = 0.02
    """Adam learning rate of the three MLPs (and the learned background)."""
    lr_final: float = 0.1
    """Learning rates decay exponentially to this fraction of their start by the end."""
    carve_resolution: int = 32
    """Resolution of the coarse carving stage (0 = no carving: the fine grid starts full)."""
    carve_steps: int = 300
    """Steps of the coarse carving stage ..."""
    carve_max_fraction: float = 0.25
    """... or this fraction of the schedule, whichever comes first."""
    carve_hits_per_step: int = 1 << 15
    """Target hits per step while carving (its grid starts full: smaller steps, more of them)."""
    carve_threshold: float = 0.02
    """A coarse cell is kept when some training ray gave a hit in it at least this weight."""
    recarve_threshold: float = 0.01
    """Entering the joint stage, cells that never carried this much compositing weight for a
    training ray in stage 1 (dilated by one cell) leave the search: hidden behind surfaces or
    empty, no training view depends on them. Real scenes leave most of a contracted grid at
    its initial opacity otherwise (fox: 78 % of the cells searched, ~125 hits per ray).
    0 = off."""
    frustum_cull: bool = True
    """Cells that no training camera sees (outside every frustum, or nearer than
    ``cull_near``) are dead from the start (training/carve.frustum_mask)."""
    cull_near: float = 0.02
    """Near plane of that test, in half-sizes of the training cube."""
    camera_clearance: float = 0.0
    """Cells within this distance of any training camera's centre (in half-sizes of the
    training cube; the world box of the cell's corners) are dead from the start: the
    photographer stood there, and a surface near one camera can explain that view alone
    (nerfacc marks cells nearer than ``near_plane`` to any camera dead; MobileNeRF drops hits
    within 0.2 of the camera). 0 = off."""
    free_before_object: float = -1.0
    """Cells that a training ray crosses before it reaches the object box are dead from the start
    (training/carve.free_before_object: the photo saw the object through them, so they are
    empty; kept, the shell quads there become shards in front of the object from every other
    camera), up to this many half-sizes of the training cube before the box (surfaces through
    the box's faces keep their cells); negative = off. Spaces without an object region inside
    the grid (box, NDC) have no such cells."""
    camera_clearance_object: float = 0.0
    """Cameras outside the object region (a contracted scene's box): cells within this fraction
    of the camera's distance to the box are dead from the start (training/carve.near_cameras),
    a scale-free clearance: what stood that close to the lens would have hidden the object
    from it. Rays that miss the box (the surroundings at the image's edges) otherwise grow
    floaters in front of their own camera. 0 = off."""
    near_gradient: float = 0.0
    """Near-camera gradient scaling ("Floaters No More"): each hit's opacity and texture
    gradients are scaled by ``clamp((t / t0)^2, 0, 1)``, ``t`` its distance from the camera and
    ``t0`` this many half-sizes of the training cube (FeatureMesh.render ``grad_near``); 0 = off."""
    cull_margin: float = 0.05
    """Its image margin, as a fraction of the image's larger side (lens distortion, offsets)."""
    weight_cull: float = 0.0
    """While opacity trains, cells whose decaying max compositing weight from training rays
    (training/carve.DecayingWeight) falls below this leave the search for good (dilated by one
    cell, so surfaces can still move); 0 = off."""
    weight_cull_every: int = 50
    """Steps between those culls (the value decays by ``weight_cull_decay`` at each)."""
    weight_cull_decay: float = 0.5
    """Decay of the remembered weights at each cull."""
    weight_cull_after: int = 100
    """Steps a model trains before its first weight cull (the first weights are all fog)."""
    stage1_end: float = 0.4
    """Fraction of the schedule trained with continuous opacity only (carving included)."""
    stage2_end: float = 0.75
    """End of the joint stage (binary loss weight rising 0 -> 1); after it, opacity is frozen
    and the binary model alone is fine-tuned with 2x2 supersampling."""
    binarize_weight: float = 0.01
    """Weight of ``Σ_i T_i α_i (1 - α_i)`` in the joint stage (ramped like the binary loss): pushes
    the opacities that rays see towards 0 or 1, so the continuous and binary models agree (lego
    100×100, 3000 steps: continuous model 26.8 -> 28.1 dB, binary 28.8 -> 28.9)."""
    binarize_from: float = 1.0
    """Where in stage 1 (a fraction of it) the binarisation term starts, ramped up to
    ``binarize_weight`` at the stage's end, so that the continuous model is already close to
    binary when the binary loss comes in; 1 = only in the joint stage."""
    supersample_joint: bool = True
    """Train the joint stage on supersampled pixels too: the binary loss sees the viewer's
    per-pixel coverage (``supersample``² sub-rays), the continuous loss each sub-ray. Off, each
    jittered single ray is asked for its pixel's average colour, which a binary model can only
    give by growing opaque blends past silhouettes (lego 100×100, 3000 steps: 26.5 dB -> 28.8)."""
    random_background_binary: bool = False
    """Keep random backgrounds (scenes with masks) in the binary-only stage too. Off: with opacity
    frozen, edge pixels' colours are fitted against the scene's own background, the one the baked
    asset is rendered on."""
    quantize_final: bool = True
    """In the last stage, see what baking produces: nearest texel of the quad patch, 8-bit features."""
    supersample: int = 2
    """Sub-samples per pixel side in the last stage (and in the shipped model)."""
    patch_from_photos: bool = True
    """At the start of the last stage, raise the texels per quad side from ``model.patch`` to
    one texel step per pixel of the median quad the training photos see (training/texels),
    within ``max_patch`` and ``asset_mb``. Fern (quads 8.4 px wide): the final model read at
    patch 5 / 9 / 17 gave 22.82 / 23.30 / 23.38 dB held out."""
    max_patch: int = 17
    """Largest patch ``patch_from_photos`` chooses (MobileNeRF's 17)."""
    asset_mb: float = 16.0
    """Estimated asset size ``patch_from_photos`` keeps within (megabytes; the estimate has run
    up to 20 % below the baked size, which heritage pages want under 20 MB)."""
    offset_weight: float = 1.0
    """Scale of the vertex-offset penalty (0.01 inside / 1000 outside the cell)."""
    appearance: bool = True
    """Per-image affine colour correction while training on photos of a real scene (scenes with
    no fixed background); never shipped: the asset renders one consistent appearance
    (models/appearance)."""
    appearance_weight: float = 0.01
    """Weight of the L2 penalty that keeps each image's correction near identity."""
    lr_appearance: float = 1e-3
    """Adam learning rate of the colour corrections."""
    pose_refine: bool = False
    """Refine each training camera's pose (an SO(3) x R^3 correction about its centre, relative
    to the mean correction; models/poses) while the continuous model trains (stages 1 and 2),
    on photos of a real scene; held-out views and the asset keep the given poses."""
    lr_pose: float = 1e-3
    """Adam learning rate of the pose corrections (radians; translations in half-sizes of the
    training cube), decayed with the others by ``lr_final`` (nerfstudio's 1e-3 -> 1e-4)."""
    distortion_weight: float = 0.0
    """Weight of the distortion loss (functional/losses.distortion_loss) while the continuous
    model trains (stages 1 and 2, never while carving), on distances in grid space (contracted
    where the space contracts) divided by the grid size: pulls each ray's weight into one
    place, so fog becomes surfaces and empty space can be culled. 0 = off. Not while carving:
    the coarse model then put every ray's weight on one layer and the carve mask kept only
    that layer, so the fine model could find nothing else (fern at 252 px, 400 steps, weight
    0.03: 1.3 hits per ray, training PSNR 16.6 dB; from stage 1 on: 21 hits per ray, 19.2)."""
    sparsity_weight: float = 1e-4
    """L1 on hit opacities, against floaters."""
    depth_weight: float = 0.02
    """Weight of the depth loss when the scene has depth (per squared world unit). 7-Scenes
    kitchen region, 7 views, 1000 steps (benchmarks/paper_tables.py's scene): 0.004 -> 0.02 took
    held-out binary PSNR 20.9 -> 21.6 dB, SSIM 0.64 -> 0.71."""
    depth_weight_binary: float = 1.0
    """In the joint stage, the depth loss also on the binary model's depth (its first opaque
    hit, through the straight-through opacity), relative to ``depth_weight`` and phased in like
    the binary loss: the continuous model can hide faint floaters in front of a surface that
    binarisation then turns into the first opaque hit. Same scene: held-out binary depth RMSE
    0.38 -> 0.20 world units at the same PSNR (21.6 / 21.5 dB)."""
    terminate_rays: bool = True
    """Early ray termination in the trace (FeatureMesh.render ``terminate``): a training ray
    ends at the hit after which its transmittance is below half the colour cut-off (1e-4) and
    the binary model has seen its second opaque hit; the hits behind are never searched,
    evaluated or back-propagated. Lego 100×100, ``fast``, 600 steps, seeds 0 / 1: binary test
    PSNR 27.30 / 27.46 dB off, 27.33 / 27.67 on; continuous 26.93 / 26.97 off, 26.78 / 27.16
    on; hits per ray 9.5 / 9.1 -> 6.0 / 5.6. 400 steps, seeds 0 / 1 / 2 (noisier): binary
    26.80 / 26.95 / 25.69 off, 26.31 / 26.90 / 26.28 on (means 26.48, 26.50). At equal time
    (2 minutes) it trains 3x the steps: +1.4 dB (benchmarks/results.md, speed-2min)."""
    stop_transmittance: float = 1e-4
    """Training rays: hits behind a transmittance below this get no colour and, with
    ``terminate_rays``, end the ray (FeatureMesh.render ``colour_eps``): they can change the
    pixel by at most this much."""
    min_hit_alpha: float = 0.0
    """With ``terminate_rays``: hits whose opacity is below this are dropped by the tracer (a
    per-hit occupancy test: they weigh at most this much, and their gradients carry the factor
    α (1 - α)); 0 = keep every hit. Lego 100×100, ``fast``, 600 steps, seeds 0 / 1, 1e-3 against
    0: hits per ray 6.1 / 5.7 -> 3.5 / 3.0, steps/s +8 / +12 %, binary test PSNR 27.17 / 27.51
    against 27.26 / 27.50 dB, continuous 26.60 / 27.21 against 26.74 / 27.12: within noise but
    not better at equal steps, so off by default."""
    occ_threshold: float = 0.01
    """Cells whose max opacity falls below this are skipped while opacity trains."""
    occ_threshold_binary: float = 0.2
    """Threshold once opacity is frozen; binary hits need opacity > 0.5, so this leaves margin."""
    occ_every: int = 16
    """Steps between occupancy updates."""
    occ_decay: float = 0.5
    """Per-update decay of a cell's remembered max opacity."""
    keep_better_model: bool = True
    """When the last stage began, the binary model is read on the held-out views as the asset
    will be (nearest texel, 8 bits) and kept in memory; if the stage's fine-tuning ends lower
    there, that model ships instead and a ``ModelKept`` event says so (issue 29: a castle job
    fell from 20.98 dB at the end of stage 2 to 19.35). Needs held-out views; a run resumed
    during the last stage has no earlier model to go back to."""
    holdout_views: int = 3
    """Held-out views (of the scene's test split, when it has one) rendered at the end of each
    stage, their mean PSNR emitted as a ``HeldOut`` event and logged (the evaluation time does
    not count against ``minutes``); 0 = none."""
    seed: int = 0
    """Seed of every random choice (rays, initialisation, occupancy samples)."""
    checkpoint_minutes: float = 5.0
    """Save a checkpoint at least this often."""
    log_every: int = 25
    """Steps between progress / metric events."""
    preview_every: float = 0.0
    """Seconds between preview renders sent to the event sink (0 = none)."""
    preview_size: int = 128
    """Longest side of preview renders."""

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        d = dict(d)
        model = ModelConfig(**_known(ModelConfig, d.pop("model", {})))
        return cls(model=model, **_known(cls, d))

    @classmethod
    def from_json(cls, text: str) -> "TrainConfig":
        return cls.from_dict(json.loads(text))


def _known(klass, d: dict) -> dict:
    names = {f.name for f in dataclasses.fields(klass)}
    unknown = set(d) - names
    if unknown:
        raise ValueError(f"unknown {klass.__name__} fields: {sorted(unknown)}")
    return dict(d)


def _tiny() -> TrainConfig:
    return TrainConfig(model=ModelConfig(resolution=32, feature_dim=8, hidden=16), steps=300,
                       carve_resolution=0,
                       hits_per_step=1 << 14, min_rays=128, max_rays=2048, occ_every=8, log_every=25,
                       checkpoint_minutes=60)


# Real captures (issue "Real captures, round 2"; fox, 1 in 8 of the 50 photos held out, 270x480,
# 5 minutes, one run each, held-out binary PSNR on 7 views): the seed's settings 17.24 dB;
# + distortion 0.01 and weight culling 17.76; + training rays stop at transmittance 1e-2 18.47;
# + hits clearer than 1e-2 dropped, binarisation from mid stage 1 18.84; distortion 0.03 19.07;
# + the texture encoding (8 levels x 2, 2^16 rows) 20.91 (2405 steps; binary = continuous at
# every stage end). Lego 100 px, 2 minutes: 27.96 -> 28.16 dB with them (more steps: fewer hits).
# Round 3 (docs/real-captures.md; fox, 2400 steps, binary / baked on the 7 held-out views):
# as above 21.25 / 16.19 (shards); whole rays with the stretch before the object box dead
# (free_before_object) 19.13 / 19.23; + each camera's clearance 0.8 of its distance to the box
# 21.89 / 21.75; + distortion 0.01 instead of 0.03 22.19 / 21.98. The distortion loss no longer
# acts while carving: there it collapsed forward-facing scenes onto one layer (fern at 252 px,
# 400 steps, 0.01: training PSNR 18.70 and 15 hits per ray in stage 1; without it in carving
# 19.43 and 22; 0.03 16.62 / 1.3 -> 19.24 / 21).
REAL_SCENE_SETTINGS = dict(distortion_weight=0.01, weight_cull=0.005,
                           stop_transmittance=0.01, min_hit_alpha=0.01, binarize_from=0.5,
                           free_before_object=0.05, camera_clearance_object=0.8)
"""Training settings both CPU and GPU presets use (see the measurements above)."""
REAL_SCENE_MODEL = dict(shell_before=True, sky=9)
"""Model settings both presets use: contracted scenes trace whole rays and end them on a sky
(docs/scene-spaces.md; fox, 2,400 steps: 22.44 / 22.43 dB binary / baked with a sky of 9 points
per face side against 21.92 / 21.93 without; the castle 13.77 / 13.69 against 13.64 / 13.60)."""


def _fast() -> TrainConfig:
    # 64^3 and 5x5 texels: measured on lego at 100x100 for 5 minutes, 64^3 matches 96^3 in test
    # PSNR (26.4 dB both) with 17 % more steps, and bakes to 43k quads / 11 MB instead of 101k
    # quads / 27 MB (128^3, patch 17: 163k quads / 110 MB). A quad then covers ~1.2 px of a
    # 100 px view, so 5 texels per side are already finer than the images. Texture detail comes
    # from the multi-resolution encoding (its finest level one cell per texel), not the corners.
    return TrainConfig(model=ModelConfig(resolution=64, patch=5, texture_levels=8, texture_log2_table=16,
                                         **REAL_SCENE_MODEL),
                       steps=100000, minutes=5.0, hits_per_step=1 << 17, **REAL_SCENE_SETTINGS)


def _quality() -> TrainConfig:
    return TrainConfig(model=ModelConfig(resolution=128, feature_dim=16, hidden=64, texture_levels=16,
                                         texture_log2_table=19, **REAL_SCENE_MODEL),
                       steps=30000, hits_per_step=1 << 20, min_rays=4096, max_rays=1 << 16, **REAL_SCENE_SETTINGS)


PRESETS = {"tiny": _tiny, "fast": _fast, "quality": _quality}
"""Named presets: ``tiny`` (tests, seconds; 32³, the seed's single-resolution features),
``fast`` (minutes on a CPU; 64³, 5×5 texels per quad, sized for images of a few hundred pixels,
an 8-level texture encoding), ``quality`` (a GPU; the paper's 128³, 17×17, 16 levels). The seed's
single-resolution grid stays one setting away: ``{"model": {"texture_levels": 0}}``."""


def preset(name: str) -> TrainConfig:
    """A fresh config of the named preset (``KeyError`` names the valid ones)."""
    if name not in PRESETS:
        raise KeyError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    return PRESETS[name]()
