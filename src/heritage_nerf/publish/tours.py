"""Guided tours: an ordered list of steps, each a saved camera with a title, Markdown text, an
optional image and language, and optionally the viewer state to show (a measurement, a section
plane, an overlay), played with smooth camera moves by the viewer (web/src/tour.ts).

A tour as stored, exported (``tours.json``) and played::

    {"title": str, "lang": "en", "steps": [
        {"title": str, "text": "Markdown", "camera": {"c2w": [16 numbers, column-major], "fovY": deg},
         "image": "https://... or a relative path" | null, "lang": "fr" | null,
         "state": {"measurement": {...} | null, "section": {...} | null, "overlay": "evidence" | null} | null}]}

(``state``: :mod:`.tour_state`, what the step shows besides its camera.)

:func:`check_tour` is the one gate: the server, the CLI and the web export all pass tours through
it, so a tour without a camera or in an unknown language never gets stored or exported.
"""

from __future__ import annotations

from heritage_nerf.publish import PublishError
from heritage_nerf.publish.languages import check_language
from heritage_nerf.publish.tour_state import check_state

MAX_STEPS = 200
MAX_TEXT = 20000


def _camera(cam, where: str) -> dict:
    # the viewer camera rules of the web export (c2w + fovY, or position + look_at), one definition
    from heritage_nerf.export.source import ExportError
    from heritage_nerf.export.web import _camera as export_camera

    if cam is None:
        raise PublishError(f"{where}: a step needs a camera (save the current view: c2w with 16 numbers and fovY)")
    try:
        return export_camera(cam, where)
    except ExportError as e:
        raise PublishError(str(e)) from None


def _string(d: dict, key: str, where: str, limit: int, required: bool) -> str:
    v = d.get(key, "")
    if v is None and not required:
        v = ""
    if not isinstance(v, str):
        raise PublishError(f"{where}.{key} must be a string")
    if required and not v.strip():
        raise PublishError(f"{where}.{key} is empty: give it one")
    if len(v) > limit:
        raise PublishError(f"{where}.{key} is longer than {limit} characters")
    return v


def _image(v, where: str) -> str | None:
    if v in (None, ""):
        return None
    if not isinstance(v, str) or len(v) > 2000:
        raise PublishError(f"{where}.image must be a URL string")
    low = v.strip().lower()
    if ":" in low.split("/", 1)[0] and not low.startswith(("http://", "https://")):
        raise PublishError(f"{where}.image: only http(s) URLs or relative paths (not {v[:30]!r})")
    return v.strip()


def check_step(step, where: str, default_lang: str, measurements: dict[str, dict] | None = None) -> dict:
    """One checked step (see the module docstring); raises :class:`PublishError`.
    ``measurements``: the project's saved measurements (id -> listed record), which a step's
    ``state.measurement`` may name by id (:func:`.tour_state.check_measurement`)."""
    if not isinstance(step, dict):
        raise PublishError(f"{where} must be an object with title, text and camera")
    out = {"title": _string(step, "title", where, 500, True), "text": _string(step, "text", where, MAX_TEXT, False),
           "camera": _camera(step.get("camera"), f"{where}.camera"), "image": _image(step.get("image"), where),
           "lang": check_language(step["lang"], f"{where}.lang") if step.get("lang") else default_lang}
    out["state"] = check_state(step.get("state"), f"{where}.state", measurements)
    return out


def check_tour(tour, measurements: dict[str, dict] | None = None) -> dict:
    """A checked, normalised copy of ``tour``; raises :class:`PublishError` naming the first bad
    field. ``measurements``: as for :func:`check_step`."""
    if not isinstance(tour, dict):
        raise PublishError("a tour must be an object with title, lang and steps")
    lang = check_language(tour.get("lang", "en"), "lang")
    steps = tour.get("steps")
    if not isinstance(steps, list) or not steps:
        raise PublishError("steps: a tour needs at least one step (a saved camera with a title)")
    if len(steps) > MAX_STEPS:
        raise PublishError(f"steps: at most {MAX_STEPS} steps")
    return {"title": _string(tour, "title", "tour", 500, True), "lang": lang,
            "steps": [check_step(s, f"steps[{i}]", lang, measurements) for i, s in enumerate(steps)]}


def check_tours(tours) -> list[dict]:
    """Each of ``tours`` through :func:`check_tour` (ids kept); ``None`` is no tours."""
    if tours is None:
        return []
    if not isinstance(tours, list):
        raise PublishError("tours must be a JSON list of tours")
    out = []
    for i, t in enumerate(tours):
        try:
            c = check_tour(t)
        except PublishError as e:
            raise PublishError(f"tour {i}: {e}") from None
        if isinstance(t, dict) and isinstance(t.get("id"), str):
            c = {"id": t["id"], **c}
        out.append(c)
    return out
