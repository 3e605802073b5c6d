"""A pipeline's plan: its time budget split over the stages, and the settings that fit it.

The user gives photos and at most a target time (``budget``, minutes: "about 10 minutes"); every
other setting follows from the data and the machine, and each comes with its reason (the job page
shows them). A setting the user gave is kept and marked so.

- **budget**: given, else :func:`default_budget` (10 minutes, plus 15 s per photo beyond 10).
- **capture** (:func:`plan_capture`): the largest SfM image size and feature count of
  :data:`CAPTURE_LADDER` whose estimated time fits :data:`CAPTURE_SHARE` of the budget, with
  exhaustive matching (every pair: robust for unordered photos), or the sequential matcher when
  even the smallest rung does not fit (many photos). The SfM size is a multiple of the training
  size the preset can use (1600 or 1200 px for a 400 px ``fast`` model) so the training downscale
  is an integer. Estimates come from :data:`RATES`, measured on the project's 2-core CPU.
- **training** (:func:`plan_training`, after the capture, from the real scene): what the budget
  leaves after the capture's *measured* time and the estimates of bake, evaluation and video
  (the bake is planned at :data:`BAKE_SHARE` of the training time), through
  :func:`heritage_nerf.training.auto.choose_training` for the preset and resolution.

The estimates also give the job's overall ETA before a stage has measured its own rate.
"""

from __future__ import annotations

import math
from dataclasses import asdict

from heritage_nerf.training.auto import Choice, Machine, choose_training, target_side

CAPTURE_SHARE = 0.2
"""Share of the budget the capture may take (SfM: features, matching, mapping)."""
BAKE_SHARE = 0.25
"""The bake's planned time as a share of the training time (issue 20's bound)."""
MIN_TRAIN_MINUTES = 1.0
"""Training never gets less than this, even when the budget is spent elsewhere."""
CAPTURE_LADDER = ((1600, 8192), (1600, 4096), (1200, 4096), (1200, 2048), (1000, 2048))
"""(SfM image size, features per image), best first."""
RATES = {
    "load_per_image": 0.6,  # decode, EXIF-rotate and resize one photo, s
    "features_per_mpix": 3.0,  # SIFT extraction, s per megapixel
    "match_per_pair": 0.15,  # matching + verification of an overlapping pair, s, plus ...
    "match_per_pair_per_mfeat2": 0.008,  # ... this per (1000 features)² per pair
    "match_bad_pair": 1.0,  # a pair that does not overlap: RANSAC runs to its trial limit, s
    "mapping_per_image": 2.0,  # incremental mapping and bundle adjustment, s per image
    "eval_per_mpix": 25.0,  # reference render + metrics of held-out views, s per megapixel
    "video_per_frame": 0.5,  # reference render + encode of one 256 px video frame, s
    "fixed": 15.0,  # start-up, writing, loading the scene and the model between stages, s
}
"""Rates of the stages on the project's 2-core CPU (divided by cores / 2 elsewhere), from
``hnerf process`` runs on the shared castle (11 photos) and fox (12 and 50 photos) captures: a
pair of neighbouring photos verifies in a fraction of a second, while a pair that shares nothing
costs about a second (RANSAC's trial limit), which is what makes exhaustive matching of many
photos slow (fox, 50 photos at 1000 px: 1,225 pairs took 6x the feature extraction)."""
SEQUENTIAL_PAIRS_PER_IMAGE = 14
"""Overlapping pairs per image: the sequential matcher's (10 neighbours, powers of two, the loop
closure); in an exhaustive match of a walk-around capture, about as many pairs overlap."""
SEQUENTIAL_FROM = 20
"""Captures of more photos than this may be matched sequentially when exhaustive does not fit."""


def default_budget(n_photos: int) -> tuple[float, str]:
    """The target minutes of a whole pipeline on ``n_photos`` photos, and why."""
    m = 10.0 + 0.25 * max(0, n_photos - 10)
    m = min(40.0, m)
    return m, (f"about {m:.0f} minutes for {n_photos} photos (10 minutes, plus 15 s per photo beyond 10): "
               "give a budget to change it")


def _speed(machine: Machine) -> float:
    """How much slower than the 2-core CPU the rates were measured on (a GPU: much faster SfM too)."""
    if machine.device == "cuda":
        return 0.25
    return 2.0 / max(1, min(machine.cpus, 16))


def capture_seconds(n: int, width: int, height: int, size: int, features: int, matcher: str,
                    machine: Machine) -> float:
    """Estimated seconds of ``process_images`` on ``n`` photos of ``width × height``: the
    measured phases of :func:`capture_phases` (writing and depth, a fixed small cost, left out)."""
    ph = capture_phases(n, width, height, size, features, matcher, machine)
    return ph["images"] + ph["features"] + ph["matching"] + ph["mapping"]


def capture_phases(n: int, width: int, height: int, size: int, features: int, matcher: str,
                   machine: Machine) -> dict:
    """Estimated seconds of the capture's phases (the order ``process_images`` runs them)."""
    scale = min(1.0, size / max(width, height))
    mpix = width * height * scale * scale / 1e6
    pairs = n * (n - 1) / 2
    good = min(pairs, n * SEQUENTIAL_PAIRS_PER_IMAGE)
    bad = pairs - good if matcher == "exhaustive" else 0.0
    r, speed = RATES, _speed(machine)
    per_pair = r["match_per_pair"] + r["match_per_pair_per_mfeat2"] * (features / 1000) ** 2
    return {"images": n * r["load_per_image"], "writing": 0.1 * n,
            "features": n * r["features_per_mpix"] * mpix * speed,
            "matching": (good * per_pair + bad * r["match_bad_pair"]) * speed,
            "mapping": n * r["mapping_per_image"] * speed, "depth": 0.05 * n}


def plan_capture(photos: list[tuple[int, int]], budget_s: float, machine: Machine, *,
                 max_size: int | None = None, max_features: int | None = None,
                 preset: str | None = None) -> tuple[dict, float, list[Choice]]:
    """``({"max_size", "max_features", "matcher"}, estimated seconds, choices)`` for photos of the
    given sizes; ``max_size`` / ``max_features`` given by the user are kept. The first of the
    ladder's rungs that fits the capture's share with exhaustive matching, else (more than
    :data:`SEQUENTIAL_FROM` photos) with sequential matching, else the cheapest."""
    n = max(1, len(photos))
    w = max((p[0] for p in photos), default=1600)
    h = max((p[1] for p in photos), default=1200)
    side = max(w, h)
    allowed = CAPTURE_SHARE * budget_s
    preset = preset or ("quality" if machine.device == "cuda" else "fast")
    target = target_side(preset)
    ladder = [(s, f) for s, f in CAPTURE_LADDER if s % target == 0 or s >= side] or list(CAPTURE_LADDER)
    if max_size is not None:
        ladder = [(max_size, f) for _, f in ladder]
    if max_features is not None:
        ladder = [(s, max_features) for s, _ in ladder]
    ladder = list(dict.fromkeys(ladder))
    options = [(rung, "exhaustive") for rung in ladder]
    if n > SEQUENTIAL_FROM:
        options += [(rung, "sequential") for rung in ladder]
    cost = {o: capture_seconds(n, w, h, o[0][0], o[0][1], o[1], machine) for o in options}
    fits = [o for o in options if cost[o] <= allowed]
    (size, feats), matcher = fits[0] if fits else min(options, key=lambda o: cost[o])
    est = cost[((size, feats), matcher)]
    choices = []
    used = min(size, side)
    if max_size is not None:
        choices.append(Choice("max_size", max_size, "as given", True))
    else:
        choices.append(Choice("max_size", size, f"camera poses from the photos at {used} px (of {side}): "
                              f"estimated {est:.0f} s for the capture, within {CAPTURE_SHARE:.0%} of the budget"
                              if fits else f"the cheapest capture settings ({used} px) for {n} photos: estimated "
                              f"{est:.0f} s, more than {CAPTURE_SHARE:.0%} of the budget"))
    choices.append(Choice("max_features", feats, "as given", True) if max_features is not None else
                   Choice("max_features", feats, f"{feats} SIFT features per photo keep the matching of "
                          f"{n} photos within the capture's share"))
    choices.append(Choice("matcher", matcher, "every pair of photos is matched (robust for photos in any order)"
                          if matcher == "exhaustive" else
                          f"{n} photos are too many to match every pair in the budget: each is matched with its "
                          "10 neighbours in file order (as a camera names them) and the first with the last"))
    return {"max_size": size, "max_features": feats, "matcher": matcher}, est, choices


def after_training_seconds(train_s: float, n_test: int, width: int, height: int, frames: int,
                           video_size: int, machine: Machine) -> dict:
    """Estimated seconds of bake, evaluation and video for a training of ``train_s`` seconds."""
    speed = _speed(machine)
    mpix = n_test * width * height / 1e6
    video = frames * RATES["video_per_frame"] * (video_size / 256) ** 2 * speed
    return {"bake": BAKE_SHARE * train_s, "evaluate": RATES["eval_per_mpix"] * mpix * speed + RATES["fixed"],
            "render": video + RATES["fixed"]}


def video_seconds(frames: int, width: int, height: int, s_per_mpix: float) -> float:
    """Estimated seconds of a video of ``frames`` frames of ``width x height`` on an asset whose
    reference render measured ``s_per_mpix`` seconds per megapixel (the evaluation's own
    renders of it), plus the fixed start-up and encoding."""
    return frames * width * height / 1e6 * s_per_mpix + RATES["fixed"]


def plan_training(n_train: int, n_test: int, width: int, height: int, remaining_s: float, machine: Machine, *,
                  frames: int, video_size: int, preset: str | None = None, downscale: int | None = None,
                  minutes: float | None = None, steps: int | None = None,
                  later: tuple[str, ...] = ("bake", "evaluate", "render"),
                  budgeted: bool = True) -> tuple[dict, dict, list[Choice]]:
    """``(training settings, estimates of the later stages, choices)`` for the captured scene
    (``n_train`` / ``n_test`` images of ``width × height``) and the seconds the budget has left.
    ``later``: the stages of the same job after training (their time comes out of the budget too).
    A given ``steps`` without ``minutes`` lets the step count alone decide (no time budget); the
    training estimate is then unknown (None) until the trainer measures its rate. ``budgeted``
    False (a lone training job given no budget): the preset's own minutes."""
    # the later stages depend on the training size: choose it first, then split the time
    first = choose_training(width, height, n_train, machine, preset=preset, downscale=downscale, minutes=1.0)
    rest = after_training_seconds(0.0, n_test, first.width, first.height, frames, video_size, machine)
    fixed = sum(rest[k] for k in ("evaluate", "render") if k in later)
    bake = BAKE_SHARE if "bake" in later else 0.0
    if minutes is not None:
        t_min, why = float(minutes), None
    elif steps is not None:
        t_min, why = None, f"the {steps} steps you gave decide the length (no time budget)"
    elif not budgeted:
        t_min = first_preset_minutes(first.preset)
        why = f"the {first.preset} preset's own budget (give a budget to change it)"
    else:
        t = (remaining_s - fixed - RATES["fixed"]) / (1.0 + bake)
        t_min = max(MIN_TRAIN_MINUTES, math.floor(t / 6.0) / 10.0)
        why = (f"what the budget leaves: {remaining_s / 60:.1f} min after the stages before, less about "
               f"{bake:.0%} of the training for the bake and {fixed / 60:.1f} min for the evaluation and video")
        if not later:
            why = f"the budget, {remaining_s / 60:.1f} min, less loading the scene"
        if t / 60.0 < MIN_TRAIN_MINUTES:
            why = (f"the budget is spent ({remaining_s / 60:.1f} min left after the capture): training gets the "
                   f"minimum of {MIN_TRAIN_MINUTES:.0f} minute; give a larger budget for a better model")
    choices = [*first.choices[:2], Choice("minutes", t_min if t_min is not None else "–", why or "as given",
                                          why is None)]
    train_s = None if t_min is None else 60.0 * t_min
    est = after_training_seconds(train_s or 0.0, n_test, first.width, first.height, frames, video_size, machine)
    if train_s is None:
        est["bake"] = None
    est = {k: v for k, v in est.items() if k in later}
    settings = {"preset": first.preset, "downscale": first.downscale, "minutes": t_min,
                "width": first.width, "height": first.height}
    return settings, est, choices


def first_preset_minutes(preset: str) -> float | None:
    from heritage_nerf.training.config import preset as get_preset

    return get_preset(preset).minutes


def choices_json(choices: list[Choice]) -> list[dict]:
    return [asdict(c) for c in choices]
