"""Validate IIIF manifests with the vendored IIIF schemas (data/iiif, see its SOURCE.md)."""

from __future__ import annotations

import json
from pathlib import Path

DATA = Path(__file__).parent / "data" / "iiif"


def v4_errors(manifest: dict) -> list[str]:
    """Errors of ``manifest`` against the Presentation 4 draft schema (the 3D Scene)."""
    from jsonschema import Draft202012Validator
    from referencing import Registry, Resource
    from referencing.jsonschema import DRAFT202012

    schemas = [json.loads(p.read_text()) for p in sorted((DATA / "v4").glob("*.json"))]
    registry = Registry().with_resources((s["$id"], Resource.from_contents(s, default_specification=DRAFT202012))
                                         for s in schemas)
    main = next(s for s in schemas if s["$id"].endswith("/main.json"))
    v = Draft202012Validator(main, registry=registry, format_checker=Draft202012Validator.FORMAT_CHECKER)
    return [f"{'/'.join(map(str, e.absolute_path))}: {e.message}" for e in v.iter_errors(manifest)]


def v3_errors(instance: dict, definition: str) -> list[str]:
    """Errors of ``instance`` against one definition of the Presentation 3 schema
    (e.g. ``"label"``, ``"metadata"``, ``"rights"``, ``"requiredStatement"``)."""
    from jsonschema import Draft7Validator

    schema = json.loads((DATA / "iiif_3_0.json").read_text())
    sub = {**schema, "$ref": f"#/classes/{definition}"} if definition in schema.get("classes", {}) else \
        {**schema, "$ref": f"#/types/{definition}"}
    return [e.message for e in Draft7Validator(sub).iter_errors(instance)]
