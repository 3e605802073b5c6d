"""What a tour step shows besides its camera: a measurement, a section plane, an overlay
(issue 31, item 3). The viewer's tour player applies it on every step (web/src/tour-state.ts).

A step's ``state`` as stored, exported and played::

    {"measurement": {"id", "kind", "points", "plane", "label", "value", "text"} | null,
     "section": {"mode": "plane" | "slab", "normal": [3], "offset": float, "thickness": float} | null,
     "overlay": "evidence" | null}

``null`` (or a missing key) is "not shown": a step with a state replays exactly that state. A whole
``state`` of ``null`` (tours saved before states existed) leaves the view as it was.

When the platform saves a tour, a step may name a saved measurement by its id; it is resolved
here into the measurement itself (what was shown), so the exported site and the embed replay it
without the platform. An id that the project does not have (deleted since) is refused, naming
the step, and nothing is stored.
"""

from __future__ import annotations

import math

from heritage_nerf.publish import PublishError

OVERLAYS = ("evidence",)
SECTION_MODES = ("plane", "slab")
MAX_TEXT = 200


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))


def check_section(s, where: str) -> dict | None:
    """A checked section (see the module docstring), ``None`` for none (or mode ``off``)."""
    if s is None:
        return None
    if not isinstance(s, dict):
        raise PublishError(f"{where}: an object {{mode, normal, offset, thickness}} or null")
    mode = s.get("mode")
    if mode == "off":
        return None
    if mode not in SECTION_MODES:
        raise PublishError(f"{where}.mode must be one of off, {', '.join(SECTION_MODES)} (got {str(mode)[:20]!r})")
    n = s.get("normal")
    if not (isinstance(n, list) and len(n) == 3 and all(_finite(x) for x in n)) or not any(float(x) for x in n):
        raise PublishError(f"{where}.normal must be three finite numbers, not all zero (the plane's normal)")
    off, thick = s.get("offset", 0.0), s.get("thickness", 0.0)
    if not _finite(off) or not _finite(thick) or float(thick) < 0:
        raise PublishError(f"{where}: offset must be a finite number and thickness a finite number >= 0 (world units)")
    return {"mode": mode, "normal": [float(x) for x in n], "offset": float(off), "thickness": float(thick)}


def check_measurement(m, where: str, measurements: dict[str, dict] | None) -> dict | None:
    """A measurement to show: a saved one's id (looked up in ``measurements``, id -> listed
    record) or the measurement itself (points checked and the value recomputed)."""
    from heritage_nerf.measure.geometry import MeasureError
    from heritage_nerf.measure.records import make_record

    if m is None:
        return None
    if isinstance(m, str):
        if measurements is None:
            raise PublishError(f"{where} names measurement {m[:40]!r}, which only the platform can look up: "
                               "export the tour from the platform (it puts the measurement in the step)")
        if m not in measurements:
            raise PublishError(f"{where}: this project has no measurement {m[:40]!r} (deleted since the step was "
                               "added?): add the step again, showing a saved measurement, or without one")
        m = {"id": m, **measurements[m]}
    if not isinstance(m, dict):
        raise PublishError(f"{where}: a saved measurement's id, or the measurement {{kind, points, ...}}")
    try:
        rec = make_record({k: m.get(k) for k in ("kind", "points", "plane", "label") if m.get(k) is not None})
    except MeasureError as e:
        raise PublishError(f"{where}: {e}") from None
    text = m.get("text")
    if not isinstance(text, str) or len(text) > MAX_TEXT:
        text = f"{rec['value']:.1f}°" if rec["kind"] == "angle" else f"{rec['value']:.4g} units"
    mid = m.get("id")
    return {"id": mid if isinstance(mid, str) else None, **rec, "text": text}


def check_state(state, where: str, measurements: dict[str, dict] | None = None) -> dict | None:
    """A step's checked state (see the module docstring); raises :class:`PublishError`."""
    if state is None:
        return None
    keys = ("measurement", "section", "overlay")
    if not isinstance(state, dict) or set(state) - set(keys):
        raise PublishError(f"{where}: an object with only {', '.join(keys)}")
    overlay = state.get("overlay")
    if overlay not in (None, *OVERLAYS):
        raise PublishError(f"{where}.overlay must be {' or '.join(OVERLAYS)} or null (got {str(overlay)[:20]!r})")
    return {"measurement": check_measurement(state.get("measurement"), f"{where}.measurement", measurements),
            "section": check_section(state.get("section"), f"{where}.section"), "overlay": overlay}
