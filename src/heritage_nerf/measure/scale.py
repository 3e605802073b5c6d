"""Metric scale of a scene or a baked asset: how many metres one scene unit is, and how we know.

Every capture is normalised into the training cube (capture/normalize.py), so scene units are
arbitrary. A :class:`Scale` records ``metres_per_unit`` with the method that set it:

- ``sensor``: an RGB-D capture, whose source unit is the metre (``normalization.scale`` is
  units per metre, so ``metres_per_unit = 1 / normalization.scale``);
- ``length``: a user gave the true distance between two points (or two photos' camera centres);
- ``exif``: camera GPS positions in the photos' EXIF, a rough prior (metres of GPS error);
- ``none``: unscaled, ``metres_per_unit`` is ``None`` and every readout must say so.

``residual`` is the *relative* standard uncertainty of ``metres_per_unit`` (0.01 = 1 %), or
``None`` when unknown. The scale never changes the trained model: it is stored beside it, in
``transforms.json`` (top-level ``"scale"``) and in the asset's ``manifest.json`` (``"scale"``),
with these key names (outside checks read them).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from heritage_nerf.files import write_atomic

METHODS = ("sensor", "length", "exif", "none")
MANIFEST = "manifest.json"
TRANSFORMS = "transforms.json"
# two points nearer than this (scene units; the scene spans about 2) are one point picked twice
MIN_SEPARATION = 1e-6


class ScaleError(ValueError):
    """Input that cannot set a scale; the message says what to do instead."""


@dataclass(frozen=True)
class Scale:
    """How many metres one scene unit is, and how that was set (see the module docstring)."""

    metres_per_unit: float | None
    """Metres per scene unit; ``None`` when unscaled."""
    method: str = "none"
    """One of :data:`METHODS`."""
    residual: float | None = None
    """Relative standard uncertainty of ``metres_per_unit`` (0.01 = 1 %); ``None``: unknown."""
    note: str = ""
    """Human-readable provenance: which points or photos, which distance."""

    def __post_init__(self):
        if self.method not in METHODS:
            raise ScaleError(f"unknown scale method {self.method!r}; use one of {', '.join(METHODS)}")
        if self.method == "none" and self.metres_per_unit is not None:
            raise ScaleError("an unscaled scene (method 'none') has no metres_per_unit")
        m = self.metres_per_unit
        if self.method != "none" and (m is None or not math.isfinite(m) or m <= 0):
            raise ScaleError(f"metres_per_unit must be a positive number, got {m!r}")

    @property
    def scaled(self) -> bool:
        return self.metres_per_unit is not None

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict | None) -> Scale:
        if not d:
            return UNSCALED
        if not isinstance(d, dict):
            raise ScaleError(f"a scale is a JSON object, got {type(d).__name__}")
        return cls(metres_per_unit=None if d.get("metres_per_unit") is None else float(d["metres_per_unit"]),
                   method=str(d.get("method", "none")),
                   residual=None if d.get("residual") is None else float(d["residual"]),
                   note=str(d.get("note", "")))

    def metres(self, units: float) -> float | None:
        """A length in scene units -> metres (``None`` when unscaled)."""
        return None if self.metres_per_unit is None else float(units) * self.metres_per_unit


UNSCALED = Scale(None, "none", None, "no scale set: lengths are in scene units")


def scale_from_points(a, b, distance_m: float, note: str = "") -> Scale:
    """The scale that makes points ``a``, ``b`` (``[3]`` scene units) ``distance_m`` metres apart."""
    try:
        d = float(distance_m)
    except (TypeError, ValueError):
        raise ScaleError(f"the distance must be a number of metres, got {distance_m!r}") from None
    if not math.isfinite(d) or d <= 0:
        raise ScaleError(f"the distance must be a positive number of metres, got {distance_m!r}")
    a, b = np.asarray(a, np.float64).reshape(-1), np.asarray(b, np.float64).reshape(-1)
    if a.shape != (3,) or b.shape != (3,) or not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ScaleError("each point needs three finite coordinates (x y z in scene units)")
    units = float(np.linalg.norm(a - b))
    if units < MIN_SEPARATION:
        raise ScaleError("the two points are the same point: pick two points some distance apart")
    return Scale(d / units, "length", 0.0,
                 note or f"{d:g} m between ({_fmt(a)}) and ({_fmt(b)}), {units:.6g} units apart")


def scale_from_lengths(pairs: list[tuple], note: str = "") -> Scale:
    """A least-squares scale from several ``(a, b, distance_m)``; ``residual`` is the relative
    RMS misfit of the lengths (0 for a single length: one length cannot check itself)."""
    if not pairs:
        raise ScaleError("give at least one known length")
    singles = [scale_from_points(a, b, d) for a, b, d in pairs]
    units = np.array([float(np.linalg.norm(np.subtract(a, b, dtype=np.float64))) for a, b, _ in pairs])
    metres = np.array([float(d) for _, _, d in pairs])
    s = float((units @ metres) / (units @ units))  # minimises sum (s*u - m)^2
    rel = (s * units - metres) / metres
    resid = float(np.sqrt(np.mean(rel ** 2))) if len(pairs) > 1 else 0.0
    return Scale(s, "length", resid, note or "; ".join(x.note for x in singles))


def scale_from_cameras(transforms: dict, image_a: str, image_b: str, distance_m: float) -> Scale:
    """The scale from the distance between two photos' camera centres, measured on site."""
    centres = camera_centres(transforms)
    missing = [n for n in (image_a, image_b) if _match(centres, n) is None]
    if missing:
        known = ", ".join(sorted(centres)[:8])
        raise ScaleError(f"no registered photo named {', '.join(missing)} in the scene "
                         f"(some of its photos: {known})")
    ka, kb = _match(centres, image_a), _match(centres, image_b)
    if ka == kb:
        raise ScaleError("the two photos are the same photo: pick two photos taken at different places")
    return scale_from_points(centres[ka], centres[kb], distance_m,
                             note=f"{float(distance_m):g} m between the cameras of {ka} and {kb}")


EARTH_RADIUS_M = 6371008.8
"""Mean Earth radius: local east/north metres from latitude / longitude differences."""
GPS_MIN_BASELINE_M = 5.0
"""Camera pairs nearer than this (by GPS) say nothing: consumer GPS errs by metres."""


def scale_from_gps(centres: dict[str, np.ndarray], gps: dict[str, tuple], up=(0.0, 0.0, 1.0),
                   min_baseline_m: float = GPS_MIN_BASELINE_M) -> Scale | None:
    """A rough scale from the photos' GPS positions (EXIF) and their camera centres (scene units).

    GPS positions become local east/north/up metres about their mean; with an altitude on every
    photo the 3-D distances are compared, else the horizontal ones (the scene's centres projected
    on the plane normal to ``up``). The scale is the median ratio metres / units over the pairs at
    least ``min_baseline_m`` apart; ``residual`` is the ratios' robust relative spread (1.4826 MAD
    / median). ``None`` with fewer than three such pairs.
    """
    names = [n for n in centres if gps.get(n)]
    if len(names) < 3:
        return None
    g = np.array([gps[n][:2] for n in names], np.float64)
    lat0 = np.radians(g[:, 0].mean())
    east = np.radians(g[:, 1] - g[:, 1].mean()) * EARTH_RADIUS_M * np.cos(lat0)
    north = np.radians(g[:, 0] - g[:, 0].mean()) * EARTH_RADIUS_M
    c = np.array([centres[n] for n in names], np.float64)
    alts = [gps[n][2] if len(gps[n]) > 2 else None for n in names]
    if all(a is not None for a in alts):
        m = np.stack([east, north, np.array(alts, np.float64)], 1)
    else:
        u = np.asarray(up, np.float64) / np.linalg.norm(up)
        m = np.stack([east, north], 1)
        c = c - (c @ u)[:, None] * u  # horizontal part
    i, j = np.triu_indices(len(names), 1)
    dm = np.linalg.norm(m[i] - m[j], axis=1)
    du = np.linalg.norm(c[i] - c[j], axis=1)
    ok = (dm >= min_baseline_m) & (du > MIN_SEPARATION)
    if ok.sum() < 3:
        return None
    r = dm[ok] / du[ok]
    s = float(np.median(r))
    spread = float(1.4826 * np.median(np.abs(r - s)) / s)
    return Scale(s, "exif", spread, f"rough prior from the GPS of {len(names)} photos (EXIF), "
                                    f"{int(ok.sum())} pairs at least {min_baseline_m:g} m apart")


def sensor_scale(transforms: dict) -> Scale | None:
    """The metric scale of an RGB-D capture (source unit the metre), or ``None``."""
    norm = transforms.get("normalization") or {}
    units = str(norm.get("source_units", "")).lower()
    if units in ("m", "metre", "metres", "meter", "meters") and norm.get("scale"):
        return Scale(1.0 / float(norm["scale"]), "sensor", None,
                     "from the depth sensor (the capture's source unit is the metre)")
    return None


def camera_centres(transforms: dict) -> dict[str, np.ndarray]:
    """``{image file name: [3] camera centre}`` of a transforms.json dictionary."""
    out = {}
    for f in transforms.get("frames", []):
        m = np.asarray(f["transform_matrix"], np.float64)
        out[str(f["file_path"])] = m[:3, 3]
    return out


def _match(centres: dict, name: str) -> str | None:
    """The frame whose file path is ``name`` or ends with it (``r_3.png`` matches ``images/r_3.png``)."""
    if name in centres:
        return name
    stem = Path(name).name
    hits = [k for k in centres if Path(k).name == stem or Path(k).stem == Path(stem).stem]
    return hits[0] if len(hits) == 1 else None


def _fmt(p) -> str:
    return " ".join(f"{v:.4g}" for v in p)


# ----------------------------------------------------------------------------- where it is stored
def read_scale(root) -> Scale:
    """The scale stored in an asset directory (``manifest.json``) or a scene directory
    (``transforms.json``; an RGB-D scene without a stored scale gives its sensor scale)."""
    root = Path(root)
    if (root / MANIFEST).is_file():
        return Scale.from_json(json.loads((root / MANIFEST).read_text()).get("scale"))
    if (root / TRANSFORMS).is_file():
        t = json.loads((root / TRANSFORMS).read_text())
        if t.get("scale"):
            return Scale.from_json(t["scale"])
        return sensor_scale(t) or UNSCALED
    raise ScaleError(f"{root} is neither a baked asset (no {MANIFEST}) nor a scene (no {TRANSFORMS})")


def write_scale(root, scale: Scale) -> Path:
    """Store ``scale`` in the asset's manifest or the scene's transforms.json (atomic rewrite of
    that one file; nothing else, and the model, is touched). Returns the file written."""
    root = Path(root)
    for name in (MANIFEST, TRANSFORMS):
        path = root / name
        if path.is_file():
            d = json.loads(path.read_text())
            d["scale"] = scale.to_json()
            return write_atomic(path, (json.dumps(d, indent=1) + "\n").encode())
    raise ScaleError(f"{root} is neither a baked asset (no {MANIFEST}) nor a scene (no {TRANSFORMS}): "
                     "bake the project first, or give the scene directory")


def format_length(units: float, scale: Scale) -> str:
    """A length for a readout: ``"1.234 m ± 0.5 %"``, ``"12.3 mm"`` or ``"0.123 units (unscaled)"``."""
    m = scale.metres(units)
    if m is None:
        return f"{units:.4g} units (unscaled)"
    text = f"{m * 1000:.1f} mm" if m < 0.01 else f"{m * 100:.2f} cm" if m < 1 else f"{m:.3f} m"
    if scale.residual:
        text += f" ± {scale.residual * 100:.1g} %"
    return text
