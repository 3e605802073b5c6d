"""Training defaults chosen from the data and the machine, each with the reason it was chosen.

A new user gives photos and, at most, a time ("about 10 minutes"); the rest must follow from what
is known: the image size, the number of photos, the device. The rules:

- **preset**: ``quality`` on a CUDA device (128³ grid, 17×17 texels), ``fast`` on a CPU (64³, 5×5).
- **training resolution** (``downscale``): the preset's texel budget decides how many pixels the
  model can use. The grid has ``resolution`` cells and ``patch`` texels per cell side, so an object
  spanning the view gets about ``resolution × patch`` texels across it; training on images much
  larger than that only spends steps on pixels the asset cannot show (issue 20: the ``fast``
  model at 1600 px saw 950 steps of 20 M pixels). The target longest side is
  ``TEXEL_MARGIN × resolution × patch`` (400 px for ``fast``), clamped to
  [``MIN_SIDE``, ``MAX_SIDE``]; the integer downscale is the smallest that brings the images
  within ``TOLERANCE`` of it. The images must also fit the memory share ``MEMORY_SHARE``.
- **minutes**: the time the caller has for training (the platform gives what its budget leaves
  after the other stages); without one, the preset's own.

A value the user gave is kept as given and marked so. :func:`peek_scene` reads a scene's image
size and count from its files' headers, without decoding the images.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

TEXEL_MARGIN = 1.25
"""Training pixels per texel across the view: a little above one, since the object rarely spans
the whole frame and the supersampled last stage averages 2×2 sub-pixels."""
MIN_SIDE = 64
"""The smallest longest side a training image is brought down to."""
MAX_SIDE = 1600
"""The largest longest side any preset trains at (the images live on the device as floats)."""
TOLERANCE = 1.15
"""An image up to this factor above the target side is kept at that downscale."""
MEMORY_SHARE = 0.25
"""Largest share of the machine's memory the training images may take (float32 RGB)."""


@dataclass
class Choice:
    """One setting of a plan: its value, where it came from and why, in words a user reads."""

    name: str
    """The setting (``preset``, ``downscale``, ``minutes``, ...)."""
    value: object
    """What was chosen (or given)."""
    why: str
    """One sentence: the reason, with the numbers it came from."""
    given: bool = False
    """True when the user set it (then ``why`` says so and nothing overrode it)."""


@dataclass
class TrainingChoice:
    """What :func:`choose_training` decided."""

    preset: str
    """``tiny`` / ``fast`` / ``quality``."""
    downscale: int
    """Integer load-time downscale of the scene's images."""
    minutes: float | None
    """Wall-clock budget of the schedule (None: the preset's or ``steps``)."""
    width: int
    """Training image width after the downscale."""
    height: int
    """Training image height after the downscale."""
    choices: list[Choice] = field(default_factory=list)
    """Every decision with its reason, in the order made."""

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Machine:
    """What the rules need to know about where training runs."""

    device: str = "cpu"
    """``cpu`` or ``cuda`` (resolved; never ``auto``)."""
    cpus: int = 1
    """CPU cores this process may use."""
    memory_bytes: int = 8 << 30
    """Memory of the device the images are kept on (RAM for a CPU, the GPU's for CUDA)."""

    @classmethod
    def detect(cls, device: str = "auto") -> "Machine":
        """This machine: ``device`` resolved (``auto``: CUDA when available), cores, memory."""
        import torch

        dev = "cuda" if device == "auto" and torch.cuda.is_available() else ("cpu" if device == "auto" else device)
        dev = "cuda" if dev.startswith("cuda") else "cpu"
        if dev == "cuda" and not torch.cuda.is_available():
            raise RuntimeError("--device cuda asked for, but no CUDA device is available (use --device cpu)")
        cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
        if dev == "cuda":
            mem = int(torch.cuda.get_device_properties(0).total_memory)
        else:
            try:
                mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
            except (ValueError, OSError, AttributeError):
                mem = 8 << 30
        return cls(dev, cpus, int(mem))


def target_side(preset: str) -> int:
    """Longest training-image side the preset's texel budget can use (see the module docstring)."""
    from heritage_nerf.training.config import preset as get_preset

    m = get_preset(preset).model
    return int(min(MAX_SIDE, max(MIN_SIDE, round(TEXEL_MARGIN * m.resolution * m.patch))))


def choose_downscale(width: int, height: int, num_images: int, preset: str, memory_bytes: int) -> tuple[int, str]:
    """``(downscale, reason)`` for images of ``width × height``: the smallest integer factor that
    brings the longest side within :data:`TOLERANCE` of :func:`target_side` and the images within
    :data:`MEMORY_SHARE` of the memory."""
    side = max(width, height)
    target = target_side(preset)
    d = max(1, math.ceil(side / (target * TOLERANCE) - 1e-9))  # 460 / (400 x 1.15) is 1, not 1 + 1e-16
    why = (f"the {preset} preset's grid can show about {target} px across a view, so the "
           f"{width}×{height} photos train at 1/{d}: {width // d}×{height // d}")
    if d == 1:
        why = (f"the {width}×{height} images are within the {target} px the {preset} preset's grid can "
               "use, so they train at full size")
    while num_images * (width // d) * (height // d) * 12 > MEMORY_SHARE * memory_bytes and side // d > MIN_SIDE:
        d += 1
        why = (f"{num_images} images at 1/{d - 1} would take more than {MEMORY_SHARE:.0%} of the "
               f"{memory_bytes / 2**30:.0f} GiB of memory, so they train at 1/{d}: {width // d}×{height // d}")
    return d, why


def choose_training(width: int, height: int, num_images: int, machine: Machine, *, preset: str | None = None,
                    downscale: int | None = None, minutes: float | None = None,
                    minutes_why: str | None = None) -> TrainingChoice:
    """Preset, downscale and minutes for a scene of ``num_images`` images of ``width × height``.

    Each of ``preset``, ``downscale`` and ``minutes`` that is given is kept (and marked as the
    user's); the others follow the module's rules. ``minutes_why`` explains a ``minutes`` the
    caller chose (the platform: what its budget leaves for training).
    """
    from heritage_nerf.training.config import PRESETS
    from heritage_nerf.training.config import preset as get_preset

    choices = []
    if preset is not None:
        choices.append(Choice("preset", preset, "as given", True))
    else:
        preset = "quality" if machine.device == "cuda" else "fast"
        why = ("a CUDA GPU trains the paper's 128³ grid with 17×17 texels" if machine.device == "cuda" else
               f"on a CPU ({machine.cpus} core{'s' if machine.cpus != 1 else ''}) the 64³ grid with 5×5 texels "
               "trains in minutes")
        choices.append(Choice("preset", preset, why))
    if preset not in PRESETS:
        raise KeyError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    if downscale is not None:
        choices.append(Choice("downscale", int(downscale), "as given", True))
    else:
        downscale, why = choose_downscale(width, height, num_images, preset, machine.memory_bytes)
        choices.append(Choice("downscale", downscale, why))
    if minutes is not None:
        choices.append(Choice("minutes", round(float(minutes), 2), minutes_why or "as given", minutes_why is None))
    else:
        own = get_preset(preset).minutes
        choices.append(Choice("minutes", own, f"the {preset} preset's own budget" if own else
                              f"the {preset} preset's step count decides"))
        minutes = own
    return TrainingChoice(preset, int(downscale), minutes, width // downscale, height // downscale, choices)


def peek_scene(path: str | Path) -> tuple[int, int, int]:
    """``(num_images, width, height)`` of a scene's training images at full size, from the files'
    headers (no image is decoded). ``num_images`` counts every listed frame (an upper bound of
    the training split). Raises ``SceneError`` where :func:`heritage_nerf.data.load_scene` would."""
    from heritage_nerf.data.images import find_image, image_size
    from heritage_nerf.data.loader import detect_format
    from heritage_nerf.data.scene import SceneError

    path = Path(path)
    fmt = detect_format(path)
    root = path.parent if path.is_file() else path
    if fmt in ("transforms", "blender"):
        name = "transforms.json" if fmt == "transforms" else "transforms_train.json"
        jpath = path if path.is_file() else root / name
        try:
            data = json.loads(jpath.read_text())
        except (OSError, ValueError) as e:
            raise SceneError(f"{jpath}: cannot read ({e})") from None
        frames = data.get("frames") or []
        for fr in frames:
            img = find_image(root / fr.get("file_path", ""))
            if img is not None:
                h, w = image_size(img)
                return len(frames), int(data.get("w", w)), int(data.get("h", h))
        raise SceneError(f"{jpath}: none of the listed image files exist")
    images = sorted(p for d in ("images", "images_4", "images_8") if (root / d).is_dir()
                    for p in (root / d).iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg"))
    if not images:
        raise SceneError(f"{root}: no images found")
    h, w = image_size(images[0])
    return sum(1 for p in images if p.parent == images[0].parent), w, h
