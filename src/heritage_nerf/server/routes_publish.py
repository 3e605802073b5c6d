"""Routes: publishing a project -- the licence picker, publish, guided tours, paradata, the
metadata as JSON-LD, the IIIF manifest (with the glb it paints), oEmbed and the embeddable viewer.

Thin: every check and every document is built in :mod:`heritage_nerf.publish`; bad input is a
4xx with the reason and nothing stored. The embeddable viewer (``/embed/{pid}/``) is the built
viewer (viewer/static) on the project's asset and tours; it must stay frameable by other sites.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from urllib.parse import urlsplit

from fastapi import APIRouter, Body, HTTPException, Request
from fastapi.responses import FileResponse, JSONResponse, Response
from pydantic import BaseModel, Field

from heritage_nerf.publish import PublishError
from heritage_nerf.server.access import can_see_public
from heritage_nerf.server.deps import asset_dir, base_url, platform_of, project_or_404, public_annotation

router = APIRouter()
JSONLD = "application/ld+json"
_glb_cache: dict[tuple, bytes] = {}
_glb_lock = threading.Lock()


def _err(e: PublishError, status: int = 422):
    return HTTPException(getattr(e, "status", status), str(e))


def _base(request: Request) -> str:
    return base_url(request)


def _meta(request: Request, pid: str) -> dict:
    from heritage_nerf.publish.records import project_meta

    project_or_404(request, pid)
    return project_meta(platform_of(request).store, pid)


# ------------------------------------------------------------------------------ licence, publish
class Publication(BaseModel):
    """What publishing needs beyond the project's fields: the rights statement (required)."""

    licence: str = Field(..., max_length=300, description="a Creative Commons or RightsStatements.org URI / label")
    identifier: str = Field("", max_length=500, description="the object's identifier (inventory number)")
    lang: str = Field("en", max_length=20, description="language of the project's texts (BCP 47)")
    photos: bool = Field(False, description="publish the capture's photos too (its views and their photos)")


@router.get("/api/licences", tags=["publish"])
def licences():
    """The statements the licence picker offers: ``[{uri, label, name}]``."""
    from heritage_nerf.publish.licences import LICENCES

    return [{"uri": u, "label": s, "name": n} for u, s, n in LICENCES]


@router.get("/api/projects/{pid}/publication", tags=["publish"])
def get_publication(pid: str, request: Request):
    project_or_404(request, pid)
    return platform_of(request).store.publication(pid) or {"licence": None, "identifier": "", "lang": "en",
                                                           "photos": False, "published": None}


@router.put("/api/projects/{pid}/publication", tags=["publish"])
def set_publication(pid: str, body: Publication, request: Request):
    """Choose the licence (and identifier, language); refused with 422 for an unknown one."""
    from heritage_nerf.publish.languages import check_language
    from heritage_nerf.publish.licences import licence_uri

    project_or_404(request, pid)
    store = platform_of(request).store
    try:
        rec = {"licence": licence_uri(body.licence), "identifier": body.identifier.strip(),
               "lang": check_language(body.lang), "photos": body.photos}
    except PublishError as e:
        raise _err(e) from None
    rec["published"] = (store.publication(pid) or {}).get("published")
    return store.set_publication(pid, rec)


@router.post("/api/projects/{pid}/publish", tags=["publish"])
def publish(pid: str, request: Request):
    """Mark the project published: refused (409) without a licence or a title; returns its links."""
    from heritage_nerf.publish.metadata import metadata_jsonld

    meta = _meta(request, pid)
    store = platform_of(request).store
    pub = store.publication(pid)
    if not pub or not pub.get("licence"):
        raise HTTPException(409, "choose a licence before publishing (PUT /api/projects/{pid}/publication with "
                                 "a Creative Commons or RightsStatements.org statement)")
    try:
        metadata_jsonld(meta, pid=pid, base=_base(request))
    except PublishError as e:
        raise _err(e, 409) from None
    pub = store.set_publication(pid, {**pub, "published": time.time()})
    return {**pub, "links": _links(request, pid)}


@router.delete("/api/projects/{pid}/publish", tags=["publish"])
def unpublish(pid: str, request: Request):
    """Take the project off the public web: from the next request on, its public page, embed,
    documents and oEmbed answer 404 to anyone without a role on it (the licence stays chosen)."""
    project_or_404(request, pid)
    store = platform_of(request).store
    pub = store.publication(pid) or {"licence": None, "identifier": "", "lang": "en"}
    return store.set_publication(pid, {**pub, "published": None})


def _links(request: Request, pid: str) -> dict:
    b = _base(request)
    return {"metadata": f"{b}api/projects/{pid}/metadata.jsonld", "iiif": f"{b}api/projects/{pid}/iiif/manifest.json",
            "oembed": f"{b}oembed?url={b}%23/projects/{pid}/viewer", "embed": f"{b}embed/{pid}/?ui=0&embed=1",
            "paradata": f"{b}api/projects/{pid}/paradata.json", "page": f"{b}#/projects/{pid}/viewer",
            "public": f"{b}p/{pid}",
            "archive": f"{b}api/projects/{pid}/archive.zip"}


# ------------------------------------------------------------------------------ tours
def _tour_or_404(request: Request, pid: str, tid: str) -> dict:
    t = platform_of(request).store.tour(tid)
    if t is None or t["project_id"] != pid:
        raise HTTPException(404, f"no tour {tid!r} in project {pid!r}: GET /api/projects/{pid}/tours lists them")
    return t


def _public_tour(t: dict) -> dict:
    return {"id": t["id"], **t["body"], "created": t["created"], "updated": t["updated"]}


def _checked(request: Request, pid: str, body) -> dict:
    """``body`` through check_tour, a step's ``state.measurement`` id resolved against the
    project's saved measurements (the measurement itself is stored: what the step showed)."""
    from heritage_nerf.publish.tours import check_tour
    from heritage_nerf.server.measurements import project_scale, public_measurement

    scale = project_scale(request, pid)
    saved = {m["id"]: {k: v for k, v in public_measurement(m, scale).items() if k not in ("id", "created")}
             for m in platform_of(request).store.measurements(pid)}
    try:
        return check_tour(body, saved)
    except PublishError as e:
        raise _err(e) from None


@router.get("/api/projects/{pid}/tours", tags=["tours"])
def list_tours(pid: str, request: Request):
    project_or_404(request, pid)
    return [_public_tour(t) for t in platform_of(request).store.tours(pid)]


@router.post("/api/projects/{pid}/tours", tags=["tours"])
def add_tour(pid: str, request: Request, body: dict = Body(...)):
    """A tour ``{title, lang, steps: [{title, text, camera: {c2w, fovY}, image?, lang?, state?}]}``."""
    project_or_404(request, pid)
    return _public_tour(platform_of(request).store.add_tour(pid, _checked(request, pid, body)))


@router.put("/api/projects/{pid}/tours/{tid}", tags=["tours"])
def update_tour(pid: str, tid: str, request: Request, body: dict = Body(...)):
    _tour_or_404(request, pid, tid)
    return _public_tour(platform_of(request).store.update_tour(tid, _checked(request, pid, body)))


@router.delete("/api/projects/{pid}/tours/{tid}", tags=["tours"])
def delete_tour(pid: str, tid: str, request: Request):
    _tour_or_404(request, pid, tid)
    platform_of(request).store.delete_tour(tid)
    return {"deleted": tid}


# ------------------------------------------------------------------------------ documents
def _artifact_dir(request: Request, pid: str, name: str) -> Path | None:
    pf = platform_of(request)
    art = pf.store.latest_artifact(pid, name)
    return pf.cfg.data_dir / art["path"] if art else None


def project_paradata(request: Request, pid: str) -> dict:
    """The paradata of a project from its latest scene, run, asset, evaluation and its uploads."""
    from heritage_nerf.publish.paradata import build_paradata

    project_or_404(request, pid)
    pf = platform_of(request)
    ev_path = _artifact_dir(request, pid, "evaluation")
    evaluation = json.loads(ev_path.read_text()) if ev_path and ev_path.is_file() else None
    uploads = [(u["name"], pf.cfg.data_dir / u["path"]) for u in pf.store.uploads(pid)
               if (pf.cfg.data_dir / u["path"]).is_file()]
    return build_paradata(scene_dir=_artifact_dir(request, pid, "scene"), run_dir=_artifact_dir(request, pid, "run"),
                          asset_dir=_artifact_dir(request, pid, "asset"), inputs=uploads or None,
                          evaluation=evaluation)


@router.get("/api/projects/{pid}/paradata.json", tags=["publish"])
def paradata(pid: str, request: Request):
    """How the model was made (docs/publish.md): inputs, capture, software, training, evaluation,
    scale, transforms."""
    return project_paradata(request, pid)


@router.get("/api/projects/{pid}/metadata.jsonld", tags=["publish"])
def metadata(pid: str, request: Request):
    """The project as Dublin Core + Europeana EDM (JSON-LD, inline context); 409 without a licence."""
    from heritage_nerf.publish.metadata import metadata_jsonld

    meta = _meta(request, pid)
    try:
        doc = metadata_jsonld(meta, pid=pid, base=_base(request), lang=meta.get("lang") or "en")
    except PublishError as e:
        raise _err(e, 409) from None
    return JSONResponse(doc, media_type=JSONLD)


def _checked_records(request: Request, pid: str) -> tuple[list[dict], list[dict]]:
    from heritage_nerf.export.source import ExportError
    from heritage_nerf.export.web import check_annotations
    from heritage_nerf.publish.records import project_records

    rec = project_records(platform_of(request).store, pid)
    try:
        notes = check_annotations([{k: v for k, v in a.items() if k != "id"} for a in rec["annotations"]])
    except ExportError as e:
        raise HTTPException(409, f"an annotation cannot be published: {e}") from None
    return notes, rec["tours"]


@router.get("/api/projects/{pid}/iiif/manifest.json", tags=["publish"])
def iiif(pid: str, request: Request):
    """A IIIF Presentation manifest with a 3D Scene: the glb, the tours' cameras, the annotations."""
    from heritage_nerf.publish.iiif import iiif_manifest

    meta = _meta(request, pid)
    asset_dir(request, pid)  # 404 before a model exists
    notes, tours = _checked_records(request, pid)
    b = _base(request)
    try:
        doc = iiif_manifest(meta, pid=pid, base=b, glb_url=f"{b}api/projects/{pid}/model.glb", tours=tours,
                            annotations=notes, lang=meta.get("lang") or "en")
    except PublishError as e:
        raise _err(e, 409) from None
    return JSONResponse(doc, media_type='application/ld+json;profile="http://iiif.io/api/presentation/4/context.json"',
                        headers={"Access-Control-Allow-Origin": "*"})


@router.get("/api/projects/{pid}/model.glb", tags=["publish"])
def model_glb(pid: str, request: Request):
    """The asset as glTF binary (what the IIIF Scene paints), made once per asset and kept in memory."""
    from heritage_nerf.export.gltf import glb_bytes

    d = asset_dir(request, pid)
    key = (str(d), (d / "manifest.json").stat().st_mtime_ns)
    with _glb_lock:
        data = _glb_cache.get(key)
        if data is None:
            data = glb_bytes(d, {k: v for k, v in _meta(request, pid).items() if isinstance(v, str)})
            _glb_cache.clear()  # one at a time: a glb is megabytes
            _glb_cache[key] = data
    return Response(data, media_type="model/gltf-binary", headers={"Access-Control-Allow-Origin": "*"})


@router.get("/oembed", tags=["publish"], responses={
    400: {"description": "no url, a malformed one, or a bad maxwidth / maxheight"},
    404: {"description": "a URL of another host, or of no project here"},
    501: {"description": "a format other than json (the oEmbed spec's answer)"}})
def oembed(request: Request, url: str = "", maxwidth: int | None = None, maxheight: int | None = None,
           format: str = "json"):  # noqa: A002  (the spec's parameter name)
    """oEmbed 1.0 (https://oembed.com/): ``rich``, an iframe of the embeddable viewer."""
    from heritage_nerf.publish.oembed import OEmbedError, oembed_response, project_of_url

    if format != "json":
        raise HTTPException(501, f"format {format!r}: this provider answers JSON only (format=json)")
    try:
        host = urlsplit(base_url(request)).netloc  # behind a proxy: the public host, not the proxy's view
        pid = project_of_url(url, host)
        if platform_of(request).store.project(pid) is None or not can_see_public(request, pid):
            raise OEmbedError(404, f"url names project {pid}, which does not exist here")
        return oembed_response(_meta(request, pid), pid=pid, base=_base(request), maxwidth=maxwidth,
                               maxheight=maxheight)
    except OEmbedError as e:
        raise HTTPException(e.status, str(e)) from None


@router.get("/api/projects/{pid}/archive.zip", tags=["publish"])
def archive(pid: str, request: Request, photos: bool = True):
    """The BagIt archival package of the project (docs/publish.md) as a zip: its uploaded photos
    (``photos=false``: only their hashes), capture, glb, OBJ, asset, paradata, JSON-LD, records."""
    from heritage_nerf.publish.export import archive_export, zip_bytes

    meta = _meta(request, pid)
    d = asset_dir(request, pid)
    pf = platform_of(request)
    notes, tours = _checked_records(request, pid)
    para = project_paradata(request, pid)
    uploads = [(u["name"], pf.cfg.data_dir / u["path"]) for u in pf.store.uploads(pid)
               if u["kind"] == "image" and (pf.cfg.data_dir / u["path"]).is_file()]
    from heritage_nerf.server.measurements import export_measurements, project_scale

    measurements = export_measurements(pf.store, pid, project_scale(request, pid))
    try:
        files = archive_export(d, meta, notes, tours, copy_photos=photos, paradata=para, measurements=measurements,
                               scene_dir=_artifact_dir(request, pid, "scene"), photos=uploads or None)
    except PublishError as e:
        raise _err(e, 409) from None
    return Response(zip_bytes(files, root=f"heritage-{pid}-archive"), media_type="application/zip",
                    headers={"Content-Disposition": f'attachment; filename="heritage-{pid}-archive.zip"'})


# ------------------------------------------------------------------------------ embeddable viewer
EMBED_HEADERS = {"Content-Security-Policy": "frame-ancestors *", "Cache-Control": "no-cache"}
"""The embed page is meant to be framed by other sites (oEmbed): say so explicitly."""


def _viewer_static() -> Path:
    from heritage_nerf.viewer.server import STATIC

    if not (STATIC / "index.html").is_file():
        raise HTTPException(501, "the web viewer is not built: run 'npm ci && npm run build' in web/")
    return STATIC


@router.get("/embed/{pid}/", include_in_schema=False)
def embed_page(pid: str, request: Request):
    project_or_404(request, pid)
    return FileResponse(_viewer_static() / "index.html", headers=EMBED_HEADERS)


@router.get("/embed/{pid}/app/{name}", include_in_schema=False)
def embed_app_file(pid: str, name: str, request: Request):
    static = _viewer_static() / "app"
    files = {p.name: p for p in static.iterdir() if p.is_file()}
    if name not in files:
        raise HTTPException(404, f"the viewer has no file {name!r}")
    return FileResponse(files[name], headers=EMBED_HEADERS)


@router.get("/embed/{pid}/asset/{name}", include_in_schema=False)
def embed_asset_file(pid: str, name: str, request: Request):
    """The asset's files, and ``tours.json`` (the project's tours, which the viewer plays)."""
    if name == "tours.json":
        project_or_404(request, pid)
        _, tours = _checked_records(request, pid)
        return JSONResponse(tours, headers=EMBED_HEADERS)
    d = asset_dir(request, pid)
    files = {p.name: p for p in d.iterdir() if p.is_file() and not p.name.startswith(".")}
    if name not in files:
        raise HTTPException(404, f"the asset has no file {name!r}")
    return FileResponse(files[name], headers=EMBED_HEADERS)


__all__ = ["router", "project_paradata", "public_annotation"]
