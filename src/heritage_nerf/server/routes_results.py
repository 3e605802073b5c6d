"""Routes: the scene's views (cameras and photos, for the preview's camera stepper) and a job's
evaluation pictures (held-out photo beside the render).

Names and indices come from the server's own lists (the scene's views, the job's recorded
evaluation); nothing here builds a path from what a client sent.
"""

from __future__ import annotations

import io
import threading
from pathlib import Path

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse, Response

from heritage_nerf.server.deps import job_or_404, platform_of, project_or_404

router = APIRouter(prefix="/api")
_cache: dict[tuple, dict] = {}
_lock = threading.Lock()


def _scene_dir(request: Request, pid: str) -> Path:
    pf = platform_of(request)
    art = pf.store.latest_artifact(pid, "scene")
    if art is None:
        raise HTTPException(404, "this project has no processed scene yet: run a process (or pipeline) job")
    return pf.cfg.data_dir / art["path"]


def views_of(request: Request, pid: str) -> dict:
    """The scene's views (cached by the scene's folder and its transforms' modification time), with
    each photo's name as the user uploaded it."""
    from heritage_nerf.capture.views import scene_views
    from heritage_nerf.data import SceneError

    d = _scene_dir(request, pid)
    t = d / "transforms.json"
    key = (str(d), t.stat().st_mtime if t.is_file() else 0.0)
    with _lock:
        if key in _cache:
            return _cache[key]
    try:
        v = scene_views(d)
    except (SceneError, OSError, ValueError) as e:
        raise HTTPException(422, f"the processed scene cannot be read ({type(e).__name__}): process the photos "
                                 "again") from None
    from heritage_nerf.server.stage_base import scene_labels

    labels = scene_labels(platform_of(request).store, pid)
    for view in v["views"]:
        view["label"] = labels.get(view["name"], view["name"])
    with _lock:
        _cache.clear()  # one scene at a time is plenty
        _cache[key] = v
    return v


@router.get("/projects/{pid}/views", tags=["asset"])
def views(pid: str, request: Request):
    """The cameras of the project's latest scene: training views first, then the held-out ones
    (``split``), each with its column-major ``c2w``, ``fovY``, size and the photo's name; plus the
    scene ``kind`` and the ``target`` the cameras look at."""
    project_or_404(request, pid)
    v = views_of(request, pid)
    return {**v, "views": [{k: x[k] for k in ("name", "label", "split", "c2w", "fovY", "width", "height")}
                           for x in v["views"]]}


@router.get("/projects/{pid}/views/{index}/photo", tags=["asset"])
def view_photo(pid: str, index: int, request: Request, size: int = 256):
    """The photo of view ``index`` (of ``GET …/views``) as a JPEG, longest side ``size`` (16..1024)."""
    project_or_404(request, pid)
    if not 16 <= size <= 1024:
        raise HTTPException(422, "size: the longest side in pixels, 16..1024")
    v = views_of(request, pid)
    if not 0 <= index < len(v["views"]):
        raise HTTPException(404, f"no view {index}: the scene has views 0..{len(v['views']) - 1}")
    view = v["views"][index]
    d = _scene_dir(request, pid)
    from PIL import Image

    from heritage_nerf.data.images import find_image

    path = find_image(d / view["file"]) if view.get("file") else None
    if path is not None and d.resolve() in path.resolve().parents:
        im = Image.open(path).convert("RGB")
    else:  # a scene format that does not list its files: load the split
        from heritage_nerf.data import load_scene
        from heritage_nerf.files import to_uint8

        scene = load_scene(d, view["split"], 1)
        im = Image.fromarray(to_uint8(scene.images[scene.names.index(view["name"])]))
    im.thumbnail((size, size))
    buf = io.BytesIO()
    im.save(buf, "JPEG", quality=85)
    # private: no shared cache (a proxy's) keeps a published photo after unpublishing
    return Response(buf.getvalue(), media_type="image/jpeg", headers={"Cache-Control": "private, max-age=600"})


@router.get("/jobs/{jid}/evaluation/{index}", tags=["jobs"])
def evaluation_pair(jid: str, index: int, request: Request):
    """Held-out view ``index`` of the job's evaluation: the photo (left) beside the render (right)."""
    job = job_or_404(request, jid)
    ev = (job["result"] or {}).get("stages", {}).get("evaluate")
    pairs = (ev or {}).get("pairs") or []
    if not 0 <= index < len(pairs):
        raise HTTPException(404, f"job {jid} has no evaluation picture {index}"
                                 + (f" (it has 0..{len(pairs) - 1})" if pairs else " (it has not been evaluated)"))
    pf = platform_of(request)
    path = pf.cfg.data_dir / ev["dir"] / pairs[index]["file"]
    if not path.is_file():
        raise HTTPException(404, f"job {jid}: evaluation picture {index} is gone (the job's files were removed)")
    return FileResponse(path, media_type="image/jpeg")
