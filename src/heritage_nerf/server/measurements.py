"""Measurements and the scale as the routes and the export zip share them (no route here, so
``routes_projects`` and ``routes_measure`` both import it without importing each other)."""

from __future__ import annotations

from fastapi import Request

from heritage_nerf.measure.records import listed
from heritage_nerf.measure.scale import UNSCALED, Scale, ScaleError, read_scale
from heritage_nerf.server.deps import platform_of


def project_scale(request: Request, pid: str) -> Scale:
    """The scale of the project's latest asset (else its scene; else unscaled)."""
    pf = platform_of(request)
    for name in ("asset", "scene"):
        art = pf.store.latest_artifact(pid, name)
        if art is not None:
            try:
                return read_scale(pf.cfg.data_dir / art["path"])
            except (ScaleError, OSError, ValueError):
                continue
    return UNSCALED


def public_measurement(m: dict, scale: Scale) -> dict:
    return {"id": m["id"], **listed(m["body"], scale), "created": m["created"]}


def export_measurements(store, pid: str, scale: Scale) -> list[dict]:
    """The project's measurements as the export zip's ``measurements.json`` lists them."""
    return [{k: v for k, v in public_measurement(m, scale).items() if k != "id"} for m in store.measurements(pid)]
