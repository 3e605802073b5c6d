"""A project's records for publishing, from the platform's store, in one place: the annotations
and the tours, shaped as the exports take them (the measurements, with their readouts in the
project's scale, come from ``server/measurements.export_measurements``)."""

from __future__ import annotations


def _body(row: dict) -> dict:
    return {"id": row["id"], **row["body"]}


def project_records(store, pid: str) -> dict:
    """``{"annotations": [...], "tours": [...]}`` of project ``pid``: each a stored body with its id
    (no timestamps), in creation order."""
    return {"annotations": [_body(a) for a in store.annotations(pid)],
            "tours": [_body(t) for t in store.tours(pid)]}


def project_meta(store, pid: str) -> dict:
    """The project's fields with its publication record merged in: the licence picked for
    publishing (a statement URI) wins over the free-text one."""
    p = store.project(pid)
    meta = {"id": pid, **p["meta"]}
    pub = store.publication(pid) or {}
    for k in ("licence", "identifier", "lang"):
        if pub.get(k):
            meta[k] = pub[k]
    meta["published"] = pub.get("published")
    return meta
