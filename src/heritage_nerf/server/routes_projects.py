"""Routes: projects (heritage metadata), uploads, annotations, the baked asset and the export zip.

Thin: check the input, call the store / uploads module, shape the answer. A project id in a URL
is checked against the database before any path is built from it, and file routes only serve
names the server itself listed.
"""

from __future__ import annotations

import asyncio
import shutil

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse, Response
from pydantic import BaseModel, Field
from python_multipart.exceptions import MultipartParseError

from heritage_nerf.server.access import principal_of, project_role, visible_projects
from heritage_nerf.server.channel import job_dir
from heritage_nerf.server.deps import asset_dir, client_of, platform_of, project_or_404, public_annotation
from heritage_nerf.server.quotas import disk_full_error, is_disk_full
from heritage_nerf.server.upload_stream import StreamedFiles
from heritage_nerf.server.uploads import Staging, UploadError

router = APIRouter(prefix="/api")


class ProjectMeta(BaseModel):
    """Heritage metadata of a project (all free text; ``title`` is what lists show)."""

    title: str = Field("", max_length=500)
    object: str = Field("", max_length=2000, description="the object or practice documented")
    place: str = Field("", max_length=2000)
    community: str = Field("", max_length=2000, description="community / bearers of the heritage")
    date: str = Field("", max_length=200)
    creator: str = Field("", max_length=2000)
    licence: str = Field("", max_length=2000, description="licence / rights")
    description: str = Field("", max_length=20000)


class Annotation(BaseModel):
    """A note pinned to the model: ``anchor`` is a 3D point in the asset's world space."""

    title: str = Field(..., max_length=500)
    text: str = Field("", max_length=20000)
    anchor: list[float] = Field(..., min_length=3, max_length=3)
    camera: dict | None = Field(None, description="optional viewpoint: {c2w: [16], fovY: deg}")


def public_project(p: dict) -> dict:
    return {"id": p["id"], **p["meta"], "created": p["created"], "updated": p["updated"]}


@router.post("/projects", tags=["projects"])
def create_project(meta: ProjectMeta, request: Request):
    """Create a project; returns ``{"id": ...}`` and its metadata. An account creating it is its owner."""
    pf = platform_of(request)
    p = pf.store.create_project(meta.model_dump())
    who = principal_of(request)
    if who.user is not None:
        pf.accounts.set_member(p["id"], who.user["id"], "owner")
    return public_project(p)


@router.get("/projects", tags=["projects"])
def list_projects(request: Request):
    """The projects the caller has a role on (all of them for an admin or a server without accounts),
    each with ``you``: the caller's role on it (owner, editor or viewer; owner for an admin)."""
    return [{**public_project(p), "you": p["you"]}
            for p in visible_projects(request, platform_of(request).store.projects())]


@router.get("/projects/{pid}", tags=["projects"])
def get_project(pid: str, request: Request):
    """The project's metadata, what it holds, and ``you``: the caller's role on it (the app shows
    only the controls that role may use; the access check of each route is the real guard)."""
    from heritage_nerf.server.extend import new_photos

    p = project_or_404(request, pid)
    store = platform_of(request).store
    return {**public_project(p), "you": project_role(request, pid), "uploads": len(store.uploads(pid)),
            "jobs": [j["id"] for j in store.jobs(pid)],
            "asset": store.latest_artifact(pid, "asset") is not None,
            # photos uploaded since the last capture (null: none yet): a pipeline with add_photos adds them
            "new_photos": new_photos(store, pid)}


@router.put("/projects/{pid}", tags=["projects"])
def update_project(pid: str, meta: ProjectMeta, request: Request):
    project_or_404(request, pid)
    return public_project(platform_of(request).store.update_project(pid, meta.model_dump()))


@router.delete("/projects/{pid}", tags=["projects"])
def delete_project(pid: str, request: Request):
    """Delete a project with its uploads, jobs and files (refused while one of its jobs runs)."""
    project_or_404(request, pid)
    pf = platform_of(request)
    if pf.store.jobs(pid, states=("running",)):
        raise HTTPException(409, "a job of this project is running: cancel it first (POST /api/jobs/{id}/cancel)")
    jobs = pf.store.jobs(pid)
    pf.store.delete_project(pid)
    shutil.rmtree(pf.cfg.data_dir / "projects" / pid, ignore_errors=True)
    for j in jobs:
        shutil.rmtree(job_dir(pf.cfg.data_dir, j["id"]), ignore_errors=True)
    return {"deleted": pid}


# ------------------------------------------------------------------------------ uploads
def public_upload(u: dict) -> dict:
    return {"id": u["id"], "kind": u["kind"], "name": u["name"], "bytes": u["bytes"], **u["info"]}


UPLOAD_BODY = {"requestBody": {"required": True, "content": {"multipart/form-data": {"schema": {
    "type": "object", "required": ["files"],
    "properties": {"files": {"type": "array", "items": {"type": "string", "format": "binary"}}}}}}}}


@router.post("/projects/{pid}/uploads", tags=["uploads"], openapi_extra=UPLOAD_BODY)
async def upload(pid: str, request: Request):
    """Photos (many), one video, or a zip (of photos or of a posed scene with transforms.json), in
    the multipart field ``files``. Each file is written as it arrives and refused past the per-file
    limit while streaming; all are checked before any is kept; on any refusal nothing is stored."""
    project_or_404(request, pid)
    pf = platform_of(request)
    pf.guards.check_rate(client_of(request))
    declared = request.headers.get("content-length", "")
    pf.guards.check_upload(pf.store, pid, int(declared) if declared.isdigit() else 0)
    staging = Staging(pf.cfg.data_dir / "projects" / pid / "uploads", pf.cfg.limits)
    try:
        try:
            stream = StreamedFiles(request.headers.get("content-type", ""), staging.dir,
                                   pf.cfg.limits.max_file_bytes, pf.cfg.limits.max_files)
        except UploadError as e:
            raise HTTPException(e.status, e.message) from None
        full = False
        try:
            async for chunk in request.stream():
                if full:
                    continue  # the rest of the body is read and dropped: the client gets the 503, not a reset
                try:
                    stream.write(chunk)  # past a refusal the rest of the body is only read, not kept
                except OSError as e:
                    if not is_disk_full(e, pf.cfg.data_dir):
                        raise
                    full = True
                    stream.close()
            if full:
                raise disk_full_error()
            received = stream.finish()
        except UploadError as e:
            raise HTTPException(e.status, e.message) from None
        except MultipartParseError:
            raise HTTPException(422, "the multipart body is malformed: send the files as multipart/form-data "
                                     "in the field 'files'") from None
        finally:
            stream.close()
        if not declared.isdigit():  # a chunked body: its size is known only now
            pf.guards.check_upload(pf.store, pid, sum(n for _, _, n in received))

        def work():
            for path, label, n in received:
                staging.add_received(path, label, n)
            return staging.commit(pf.store, pid, pf.cfg.data_dir)

        try:
            rows = await asyncio.to_thread(work)  # decoding photos and videos blocks: off the event loop
        except UploadError as e:
            raise HTTPException(e.status, e.message) from None
        except Exception as e:  # noqa: BLE001  (only a full disk is answered here; the rest is re-raised)
            if is_disk_full(e, pf.cfg.data_dir):
                raise disk_full_error() from None
            raise
    finally:
        staging.cleanup()
    return {"files": [public_upload(u) for u in rows]}


@router.get("/projects/{pid}/uploads", tags=["uploads"])
def list_uploads(pid: str, request: Request):
    project_or_404(request, pid)
    return {"files": [public_upload(u) for u in platform_of(request).store.uploads(pid)]}


@router.get("/projects/{pid}/uploads/{uid}/thumbnail", tags=["uploads"])
def upload_thumbnail(pid: str, uid: str, request: Request, size: int = 160):
    """A small JPEG of an uploaded photo (longest side ``size``, 16..512), for the web app's lists."""
    project_or_404(request, pid)
    pf = platform_of(request)
    u = pf.store.upload(uid)
    if u is None or u["project_id"] != pid:
        raise HTTPException(404, f"no upload {uid!r} in project {pid!r}: GET /api/projects/{pid}/uploads lists them")
    if u["kind"] != "image":
        raise HTTPException(404, f"upload {uid} is a {u['kind']}: only photos have thumbnails")
    if not 16 <= size <= 512:
        raise HTTPException(422, "size: the longest side in pixels, 16..512")
    import io

    from PIL import Image

    with Image.open(pf.cfg.data_dir / u["path"]) as im:
        im = im.convert("RGB")
        im.thumbnail((size, size))
        buf = io.BytesIO()
        im.save(buf, "JPEG", quality=80)
    return Response(buf.getvalue(), media_type="image/jpeg", headers={"Cache-Control": "max-age=3600"})


@router.get("/projects/{pid}/scene", tags=["asset"])
def scene_summary(pid: str, request: Request, max_points: int = 4000):
    """The latest processed scene, small: a sample of its sparse points (``[x, y, z, r, g, b]``,
    colours in 0..1) and its cameras (column-major camera-to-world), for the web app's point view
    and its first preview camera."""
    import json

    import numpy as np

    project_or_404(request, pid)
    pf = platform_of(request)
    art = pf.store.latest_artifact(pid, "scene")
    if art is None:
        raise HTTPException(404, "this project has no processed scene yet: run a process (or pipeline) job")
    d = pf.cfg.data_dir / art["path"]
    points = []
    if (d / "sparse_points.npy").is_file():
        a = np.load(d / "sparse_points.npy")
        if len(a) > max(1, max_points):
            a = a[np.linspace(0, len(a) - 1, max(1, max_points)).astype(int)]
        points = np.round(a.astype(np.float64), 4).tolist()
    cameras = []
    for t in sorted(d.rglob("transforms*.json"))[:4]:
        try:
            frames = json.loads(t.read_text()).get("frames", [])
            cameras += [np.asarray(f["transform_matrix"], np.float64).T.reshape(-1).round(6).tolist() for f in frames]
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return {"points": points, "cameras": cameras[:1000]}


# ------------------------------------------------------------------------------ annotations
def annotation_or_404(request: Request, pid: str, aid: str) -> dict:
    a = platform_of(request).store.annotation(aid)
    if a is None or a["project_id"] != pid:
        raise HTTPException(404, f"no annotation {aid!r} in project {pid!r}: list them with "
                                 f"GET /api/projects/{pid}/annotations")
    return a


@router.post("/projects/{pid}/annotations", tags=["annotations"])
def add_annotation(pid: str, body: Annotation, request: Request):
    project_or_404(request, pid)
    return public_annotation(platform_of(request).store.add_annotation(pid, body.model_dump()))


@router.get("/projects/{pid}/annotations", tags=["annotations"])
def list_annotations(pid: str, request: Request):
    project_or_404(request, pid)
    return [public_annotation(a) for a in platform_of(request).store.annotations(pid)]


@router.put("/projects/{pid}/annotations/{aid}", tags=["annotations"])
def update_annotation(pid: str, aid: str, body: Annotation, request: Request):
    annotation_or_404(request, pid, aid)
    return public_annotation(platform_of(request).store.update_annotation(aid, body.model_dump()))


@router.delete("/projects/{pid}/annotations/{aid}", tags=["annotations"])
def delete_annotation(pid: str, aid: str, request: Request):
    annotation_or_404(request, pid, aid)
    platform_of(request).store.delete_annotation(aid)
    return {"deleted": aid}


# ------------------------------------------------------------------------------ asset, export
@router.get("/projects/{pid}/asset/{name}", tags=["asset"])
def asset_file(pid: str, name: str, request: Request):
    """A file of the project's latest baked asset (``manifest.json``, ``shape0.mesh.bin``, ...)."""
    d = asset_dir(request, pid)
    files = {p.name: p for p in d.iterdir() if p.is_file() and not p.name.startswith(".")}
    if name not in files:  # only names the server listed: never a path the client builds
        raise HTTPException(404, f"the asset has no file {name!r}; it has: {', '.join(sorted(files))}")
    return FileResponse(files[name])


@router.get("/projects/{pid}/export", tags=["asset"])
def export(pid: str, request: Request):
    """A zip with the asset, the built viewer, the metadata and the annotations: a static site."""
    p = project_or_404(request, pid)
    d = asset_dir(request, pid)
    try:
        from heritage_nerf.publish.export import site_zip
    except ImportError:
        raise HTTPException(501, "this hnerf has no web export (heritage_nerf.publish.export): update hnerf") from None
    meta = {"id": pid, **p["meta"]}
    notes = [{k: v for k, v in public_annotation(a).items() if k not in ("created", "updated")}
             for a in platform_of(request).store.annotations(pid)]
    from heritage_nerf.publish.records import project_meta, project_records  # issue 22: tours, licence

    meta = {**meta, **{k: v for k, v in project_meta(platform_of(request).store, pid).items() if v}}
    tours = [{k: v for k, v in t.items() if k != "id"}
             for t in project_records(platform_of(request).store, pid)["tours"]]
    data = site_zip(d, meta, notes, tours=tours, base_url=str(request.base_url))
    if (d / "views.json").is_file():  # the capture's cameras: the exported viewer opens where the photos were taken
        import io
        import zipfile

        buf = io.BytesIO(data)
        with zipfile.ZipFile(buf, "a") as z:
            info = zipfile.ZipInfo("asset/views.json", (1980, 1, 1, 0, 0, 0))
            info.compress_type, info.external_attr = zipfile.ZIP_DEFLATED, 0o644 << 16
            z.writestr(info, (d / "views.json").read_bytes())
        data = buf.getvalue()
    from heritage_nerf.export.web import with_measurements  # issue 21: the saved measurements
    from heritage_nerf.server.measurements import export_measurements, project_scale

    data = with_measurements(data, export_measurements(platform_of(request).store, pid, project_scale(request, pid)))
    return Response(data, media_type="application/zip",
                    headers={"Content-Disposition": f'attachment; filename="heritage-{pid}.zip"'})
