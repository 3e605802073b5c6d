"""A IIIF Presentation manifest of a project with a 3D Scene, as the IIIF 3D work (the
Presentation 4 draft) describes one: the Scene is painted with the glb model, each tour step's
camera is a ``PerspectiveCamera`` placed in it (a point selector for the position, a
``RotateTransform`` for where it looks) and each annotation is a commenting annotation on a point
of the Scene. The descriptive properties (label, summary, metadata, rights, requiredStatement)
are those of Presentation 3, which the draft keeps.

IIIF scenes are y-up, right-handed, in the glb's frame: positions here are the glb's
(``world_to_gltf`` of the glb export, :func:`heritage_nerf.export.mobilenerf.up_rotation`), so a
camera saved in the viewer (world, z-up) is turned the same way as the model.
"""

from __future__ import annotations

import math

import numpy as np

from heritage_nerf.publish import PublishError
from heritage_nerf.publish.licences import known_licence

CONTEXT = "http://iiif.io/api/presentation/4/context.json"


def _lng(text: str, lang: str = "en") -> dict:
    return {lang: [text]}


def euler_xyz(r: np.ndarray) -> tuple[float, float, float]:
    """Degrees ``(x, y, z)`` with ``r = Rz(z) @ Ry(y) @ Rx(x)``: rotate about x, then y, then z
    (fixed axes), the order of the draft's ``RotateTransform``."""
    sy = -float(r[2, 0])
    y = math.asin(max(-1.0, min(1.0, sy)))
    if abs(sy) < 1 - 1e-9:
        x = math.atan2(r[2, 1], r[2, 2])
        z = math.atan2(r[1, 0], r[0, 0])
    else:  # gimbal lock: put all the turn about x
        x = math.atan2(-r[1, 2], r[1, 1])
        z = 0.0
    return tuple(round(math.degrees(a), 6) + 0.0 for a in (x, y, z))


def camera_in_scene(camera: dict, to_scene: np.ndarray) -> tuple[list[float], tuple[float, float, float]]:
    """The position and ``RotateTransform`` angles (degrees) of a viewer camera (``c2w`` column
    major, OpenGL axes: looks along -z, y up, as a IIIF camera does) in the Scene's frame."""
    m = np.asarray(camera["c2w"], np.float64).reshape(4, 4).T  # column-major -> row-major
    pos = to_scene @ m[:3, 3]
    rot = to_scene @ m[:3, :3]
    return [round(float(v), 6) for v in pos], euler_xyz(rot)


def iiif_manifest(meta: dict, *, pid: str, base: str, glb_url: str, tours: list[dict], annotations: list[dict],
                  up=(0.0, 0.0, 1.0), lang: str = "en") -> dict:
    """The manifest as a dict.

    Args:
        meta: the project's fields (``title``, ``description``, ``creator``, ``licence``, ...).
        pid: the project id; ``base``: absolute http(s) URL ending in ``/`` the ids live under.
        glb_url: absolute URL of the glb model; tours: checked tours (:func:`..tours.check_tours`);
        annotations: checked annotations (``title``, ``text``, ``anchor`` world point).
        up: the world's up axis (the glb export's ``--up``).
    Raises: :class:`PublishError` for a base that is not an absolute http(s) URL.
    """
    from heritage_nerf.export.mobilenerf import up_rotation

    if not base.startswith(("http://", "https://")):
        raise PublishError(f"the IIIF manifest needs an absolute http(s) base URL, not {base!r}")
    base = base if base.endswith("/") else base + "/"
    root = f"{base}api/projects/{pid}/iiif"
    to_scene = up_rotation(up)
    title = str(meta.get("title") or meta.get("object") or pid)
    scene_id = f"{root}/scene/1"
    painting = [{"id": f"{scene_id}/annotation/model", "type": "Annotation", "motivation": ["painting"],
                 "body": {"id": glb_url, "type": "Model", "format": "model/gltf-binary"},
                 "target": {"id": scene_id, "type": "Scene"}}]
    for t, tour in enumerate(tours):
        for s, step in enumerate(tour["steps"]):
            pos, (rx, ry, rz) = camera_in_scene(step["camera"], to_scene)
            cam = {"id": f"{root}/tour/{t + 1}/camera/{s + 1}", "type": "PerspectiveCamera",
                   "label": _lng(step["title"], step.get("lang") or tour["lang"]),
                   "fieldOfView": float(step["camera"]["fovY"])}
            painting.append({
                "id": f"{root}/tour/{t + 1}/step/{s + 1}", "type": "Annotation", "motivation": ["painting"],
                "label": _lng(f"{tour['title']}: {step['title']}", tour["lang"]),
                "body": {"id": f"{cam['id']}/placed", "type": "SpecificResource", "source": cam,
                         "transform": [{"type": "RotateTransform", "x": rx, "y": ry, "z": rz}]},
                "target": {"id": f"{root}/tour/{t + 1}/step/{s + 1}/target", "type": "SpecificResource",
                           "source": {"id": scene_id, "type": "Scene"},
                           "selector": [{"type": "PointSelector", "x": pos[0], "y": pos[1], "z": pos[2]}]}})
    comments = []
    for i, a in enumerate(annotations):
        p = [round(float(v), 6) for v in to_scene @ np.asarray(a["anchor"], np.float64)]
        text = a["title"] + (f"\n\n{a['text']}" if a.get("text") else "")
        comments.append({"id": f"{root}/note/{i + 1}", "type": "Annotation", "motivation": ["commenting"],
                         "body": {"type": "TextualBody", "value": text, "format": "text/plain", "language": [lang]},
                         "target": {"id": f"{root}/note/{i + 1}/target", "type": "SpecificResource",
                                    "source": {"id": scene_id, "type": "Scene"},
                                    "selector": [{"type": "PointSelector", "x": p[0], "y": p[1], "z": p[2]}]}})
    scene = {"id": scene_id, "type": "Scene", "label": _lng(title, lang),
             "items": [{"id": f"{scene_id}/page/1", "type": "AnnotationPage", "items": painting}]}
    if comments:
        scene["annotations"] = [{"id": f"{scene_id}/notes", "type": "AnnotationPage", "items": comments}]
    out = {"@context": CONTEXT, "id": f"{root}/manifest.json", "type": "Manifest", "label": _lng(title, lang)}
    if meta.get("description"):
        out["summary"] = _lng(str(meta["description"]), lang)
    rows = [(k, str(meta[k])) for k in ("object", "creator", "date", "place", "community", "identifier")
            if isinstance(meta.get(k), str) and meta[k].strip()]
    if rows:
        out["metadata"] = [{"label": _lng(k, "en"), "value": _lng(v, lang)} for k, v in rows]
    rights = known_licence(meta.get("licence"))
    if rights:
        out["rights"] = rights
    if meta.get("creator"):
        out["requiredStatement"] = {"label": _lng("Attribution", "en"), "value": _lng(str(meta["creator"]), lang)}
    out["items"] = [scene]
    return out
