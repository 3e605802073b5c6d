"""Routes: measurements saved with a project, and the project's metric scale (issue 21).

Measurements are what the viewer's measuring tool picks on the model (docs/viewer.md, "Measuring"):
points in the asset's world space (scene units), a kind, a label. The server recomputes the value
from the points with heritage_nerf.measure.geometry (the maths web/src/units.ts repeats), so a
stored value always matches its points. The scale (heritage_nerf.measure.scale) is set from two
picked points or two photos' camera centres and a distance in metres; it is written into the
project's scene (``transforms.json``) and into every baked asset of the project
(``manifest.json``), never into the model. Bad input is refused with a 4xx message before
anything is written.
"""

from __future__ import annotations

import json
import math
from typing import Any, Literal

import numpy as np
from fastapi import APIRouter, HTTPException, Request
from pydantic import BaseModel, Field

from heritage_nerf.measure.geometry import MeasureError
from heritage_nerf.measure.records import MAX_POINTS, check_point, make_record
from heritage_nerf.measure.scale import (
    UNSCALED,
    Scale,
    ScaleError,
    scale_from_cameras,
    scale_from_points,
    sensor_scale,
    write_scale,
)
from heritage_nerf.server.deps import platform_of, project_or_404
from heritage_nerf.server.measurements import project_scale, public_measurement

router = APIRouter(prefix="/api")


class Plane(BaseModel):
    """A ground plane: a point on it and its normal (scene units; the normal need not be unit)."""

    point: list[Any] = Field(..., description="[x, y, z]")
    normal: list[Any] = Field(..., description="[x, y, z]")


class Measurement(BaseModel):
    """A measurement as the viewer's tool makes it. ``points`` (scene units): distance 2; polyline
    2 or more; height the ground (1 point, with ``plane.normal`` or +z as up, or 3 points) then the
    measured point; angle 3 (the vertex in the middle). ``value`` is recomputed by the server."""

    kind: Literal["distance", "polyline", "height", "angle"]
    points: list[Any] = Field(..., max_length=MAX_POINTS)
    plane: Plane | None = None
    label: str = Field("", max_length=500)
    value: float | None = Field(None, description="ignored: the server computes it from the points")


def _point(v, where: str) -> np.ndarray:
    try:
        return check_point(v, where)
    except MeasureError as e:
        raise HTTPException(422, str(e)) from None


@router.post("/projects/{pid}/measurements", tags=["measurements"])
def add_measurement(pid: str, body: Measurement, request: Request):
    """Save a measurement; the answer has the value the server computed and its readout."""
    project_or_404(request, pid)
    try:
        stored = make_record(body.model_dump(exclude={"value"}))
    except MeasureError as e:
        raise HTTPException(422, str(e)) from None
    m = platform_of(request).store.add_measurement(pid, stored)
    return public_measurement(m, project_scale(request, pid))


@router.get("/projects/{pid}/measurements", tags=["measurements"])
def list_measurements(pid: str, request: Request):
    project_or_404(request, pid)
    scale = project_scale(request, pid)
    return [public_measurement(m, scale) for m in platform_of(request).store.measurements(pid)]


@router.delete("/projects/{pid}/measurements/{mid}", tags=["measurements"])
def delete_measurement(pid: str, mid: str, request: Request):
    project_or_404(request, pid)
    store = platform_of(request).store
    m = store.measurement(mid)
    if m is None or m["project_id"] != pid:
        raise HTTPException(404, f"no measurement {mid!r} in project {pid!r}: list them with "
                                 f"GET /api/projects/{pid}/measurements")
    store.delete_measurement(mid)
    return {"deleted": mid}


# ------------------------------------------------------------------------------ scale
class ScaleRequest(BaseModel):
    """A known length: two points picked on the model (scene units) or two photos (their file
    names, as uploaded or as in the scene), and the true distance between them in metres."""

    points: list[Any] | None = Field(None, description="[[x, y, z], [x, y, z]]")
    cameras: list[str] | None = Field(None, description="[photo a, photo b]")
    distance_m: float = Field(..., description="metres")


def _targets(request: Request, pid: str) -> tuple[list, object]:
    """``(asset dirs, scene dir or None)`` the scale is written to; 409 without an asset."""
    pf = platform_of(request)
    assets = [pf.cfg.data_dir / a["path"] for a in pf.store.artifacts(project=pid, name="asset")]
    assets = [d for d in assets if (d / "manifest.json").is_file()]
    if not assets:
        raise HTTPException(409, "this project has no baked asset yet: a scale is set on the model, so run a "
                                 "pipeline (or bake) job first")
    scene = pf.store.latest_artifact(pid, "scene")
    sd = pf.cfg.data_dir / scene["path"] if scene else None
    return assets, sd if sd is not None and (sd / "transforms.json").is_file() else None


def _write(assets: list, scene, scale: Scale) -> None:
    if scene is not None:
        write_scale(scene, scale)
    for d in assets:
        write_scale(d, scale)


def _photo_name(request: Request, pid: str, name: str) -> str:
    """A photo's name as uploaded -> its name in the scene (the names the capture gave them)."""
    from heritage_nerf.server.stages import scene_labels

    back = {label: scene for scene, label in scene_labels(platform_of(request).store, pid).items()}
    return back.get(name, name)


@router.get("/projects/{pid}/scale", tags=["scale"])
def get_scale(pid: str, request: Request):
    """The project's scale: ``metres_per_unit`` (null when unscaled), ``method``, ``residual``
    (relative), ``note``."""
    project_or_404(request, pid)
    return project_scale(request, pid).to_json()


@router.post("/projects/{pid}/scale", tags=["scale"])
def set_scale(pid: str, body: ScaleRequest, request: Request):
    """Set (or re-set) the scale from a known length; written into the scene and the asset(s)."""
    project_or_404(request, pid)
    if (body.points is None) == (body.cameras is None):
        raise HTTPException(422, 'give either "points": [[x, y, z], [x, y, z]] (picked on the model) or '
                                 '"cameras": [photo a, photo b], with "distance_m"')
    if not (math.isfinite(body.distance_m) and body.distance_m > 0):
        raise HTTPException(422, f"distance_m must be a positive number of metres, got {body.distance_m}")
    assets, scene = _targets(request, pid)
    try:
        if body.points is not None:
            if len(body.points) != 2:
                raise HTTPException(422, f"give exactly two points, got {len(body.points)}")
            a, b = (_point(p, f"point {i + 1}") for i, p in enumerate(body.points))
            scale = scale_from_points(a, b, body.distance_m)
        else:
            if len(body.cameras) != 2:
                raise HTTPException(422, f"give exactly two photos, got {len(body.cameras)}")
            if scene is None:
                raise HTTPException(409, "this project has no processed scene, so no camera positions: pick two "
                                         "points on the model instead")
            transforms = json.loads((scene / "transforms.json").read_text())
            names = [_photo_name(request, pid, n) for n in body.cameras]
            scale = scale_from_cameras(transforms, names[0], names[1], body.distance_m)
    except ScaleError as e:
        raise HTTPException(422, str(e)) from None
    _write(assets, scene, scale)
    return scale.to_json()


@router.delete("/projects/{pid}/scale", tags=["scale"])
def remove_scale(pid: str, request: Request):
    """Forget a set scale: back to what the capture gives (the depth sensor's metres for an RGB-D
    capture, else unscaled). 409 when the scale is the sensor's own (nothing to remove)."""
    project_or_404(request, pid)
    assets, scene = _targets(request, pid)
    if project_scale(request, pid).method == "sensor":
        raise HTTPException(409, "this scale comes from the depth sensor (the capture measured in metres), so "
                                 "removing it would bring it straight back: set a scale from a known length to "
                                 "replace it")
    base = sensor_scale(json.loads((scene / "transforms.json").read_text())) if scene is not None else None
    scale = base or UNSCALED
    _write(assets, scene, scale)
    return scale.to_json()


@router.get("/projects/{pid}/weak-regions", tags=["measurements"])
def weak_regions(pid: str, request: Request):
    """The weakly seen regions of the project's asset (``weak_regions.json``, written after the
    bake: measure/weak_list.py), each with its thumbnail's URL; 404 when the asset has none, 409
    when the list belongs to another asset."""
    from heritage_nerf.measure.evidence import EvidenceError
    from heritage_nerf.measure.weak_list import WEAK_REGIONS, check_region_list
    from heritage_nerf.server.deps import asset_dir

    d = asset_dir(request, pid)
    path = d / WEAK_REGIONS
    if not path.is_file():
        raise HTTPException(404, "this asset has no weak-region list: it is written after each bake (one with an "
                                 "evidence map); run the processing again")
    try:
        doc = check_region_list(json.loads(path.read_text()), json.loads((d / "manifest.json").read_text()))
    except (EvidenceError, ValueError) as e:
        raise HTTPException(409, str(e)) from None
    base = f"/api/projects/{pid}/asset/"
    regions = [{**r, "thumbnail_url": base + r["thumbnail"] if r.get("thumbnail") else None} for r in doc["regions"]]
    return {**doc, "regions": regions}
