"""The publishing files of the two exports that carry them, built here so the exporters stay
small: the archive (:func:`archive_export`) and the published static site (:func:`site_files`:
the web export of heritage_nerf.export.web plus :func:`web_publish_files`: tours, paradata,
JSON-LD, IIIF manifest with its glb, oEmbed). The arrows run one way: publish imports export,
export never imports publish."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

from heritage_nerf.publish import PublishError

#: Where a static export is assumed to be served when no ``--base-url`` is given (python -m
#: http.server in the export's folder); IIIF ids must be absolute http(s) URLs.
DEFAULT_BASE = "http://127.0.0.1:8000/"
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


def _json(obj) -> bytes:
    return (json.dumps(obj, indent=2, ensure_ascii=False, allow_nan=False) + "\n").encode()


def zip_bytes(files: dict[str, bytes], root: str = "") -> bytes:
    """``files`` as zip bytes (sorted, fixed timestamps), under the folder ``root`` when given."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name in sorted(files):
            info = zipfile.ZipInfo(f"{root}/{name}" if root else name, _ZIP_TIME)
            info.compress_type = zipfile.ZIP_STORED if name.endswith((".png", ".jpg", ".glb")) else zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, files[name])
    return buf.getvalue()


def _checked(metadata, annotations, tours):
    from heritage_nerf.export.source import ExportError
    from heritage_nerf.export.web import check_annotations
    from heritage_nerf.publish.tours import check_tours

    if metadata is not None and not isinstance(metadata, dict):
        raise PublishError("metadata must be a JSON object")
    try:
        notes = check_annotations(annotations or [])
    except ExportError as e:
        raise PublishError(str(e)) from None
    return notes, check_tours(tours)


def archive_export(asset_dir, metadata: dict | None, annotations: list | None, tours: list | None, *,
                   copy_photos: bool = True, up=(0.0, 0.0, 1.0), paradata: dict | None = None,
                   scene_dir=None, photos=None, measurements=None) -> dict[str, bytes]:
    """The BagIt package of an asset (:func:`heritage_nerf.publish.archive.archive_files`); the
    run and capture are found from the asset's ``manifest.source`` unless given."""
    from heritage_nerf.publish.archive import archive_files
    from heritage_nerf.publish.metadata import metadata_jsonld
    from heritage_nerf.publish.paradata import paradata_for_asset

    meta = dict(metadata) if metadata else {"title": Path(asset_dir).resolve().name}
    notes, tours = _checked(meta, annotations, tours)
    if not (Path(asset_dir) / "manifest.json").is_file():
        raise PublishError(f"{asset_dir} is not a baked asset (no manifest.json): give a folder hnerf bake wrote")
    para = paradata or paradata_for_asset(asset_dir, up=up)
    if scene_dir is None:
        src = json.loads((Path(asset_dir) / "manifest.json").read_text()).get("source", {})
        scene_dir = src.get("data") if src.get("data") and Path(src["data"]).is_dir() else None
    pid = str(meta.get("id") or meta.get("identifier") or Path(asset_dir).resolve().name)
    jsonld = metadata_jsonld(meta, pid=pid, require_licence=False)
    return archive_files(asset_dir, metadata=meta, paradata=para, annotations=notes, tours=tours,
                         measurements=measurements, scene_dir=scene_dir, photos=photos, copy_photos=copy_photos,
                         jsonld=jsonld)


_GLB_CACHE: dict[tuple, bytes] = {}


def _glb(asset_dir, meta: dict, up) -> bytes:
    """The glb export, remembered for the last asset (by its manifest's time): a web export made
    twice in one process (the server's, the tests') encodes the texture once."""
    from heritage_nerf.export.gltf import glb_bytes

    man = Path(asset_dir) / "manifest.json"
    key = (str(Path(asset_dir).resolve()), man.stat().st_mtime_ns if man.is_file() else 0,
           json.dumps(meta, sort_keys=True), tuple(up))
    if key not in _GLB_CACHE:
        _GLB_CACHE.clear()
        _GLB_CACHE[key] = glb_bytes(asset_dir, meta, up)
    return _GLB_CACHE[key]


def web_publish_files(asset_dir, metadata: dict, annotations: list[dict], tours: list | None, *,
                      base_url: str | None = None, up=(0.0, 0.0, 1.0),
                      paradata: dict | None = None) -> dict[str, bytes]:
    """What the static web export adds for publishing: ``tours.json`` (also ``asset/tours.json``,
    where the viewer looks), ``paradata.json``, ``metadata.jsonld``, ``model.glb`` with the IIIF
    ``iiif-manifest.json`` that paints it, and ``oembed.json`` (the oEmbed answer for the page)."""
    from heritage_nerf.publish.iiif import iiif_manifest
    from heritage_nerf.publish.metadata import metadata_jsonld
    from heritage_nerf.publish.oembed import oembed_response
    from heritage_nerf.publish.paradata import paradata_for_asset

    notes, tours = _checked(metadata, annotations, tours)
    base = base_url or DEFAULT_BASE
    base = base if base.endswith("/") else base + "/"
    pid = str(metadata.get("id") or "model")
    files = {"tours.json": _json(tours), "asset/tours.json": _json(tours),
             "paradata.json": _json(paradata or paradata_for_asset(asset_dir, up=up))}
    files["metadata.jsonld"] = _json(metadata_jsonld(metadata, pid=pid, require_licence=False,
                                                     lang=metadata.get("lang") or "en"))
    files["model.glb"] = _glb(asset_dir, {k: v for k, v in metadata.items() if isinstance(v, str)}, up)
    man = iiif_manifest(metadata, pid=pid, base=base, glb_url=f"{base}model.glb", tours=tours, annotations=notes,
                        up=up, lang=metadata.get("lang") or "en")
    man["id"] = f"{base}iiif-manifest.json"  # the static file's own address
    files["iiif-manifest.json"] = _json(man)
    files["oembed.json"] = _json(oembed_response(metadata, pid=pid, base=base,
                                                 embed_url=f"{base}viewer/index.html?ui=0&embed=1&asset=../asset/"))
    return files


OEMBED_LINK = b'<link rel="alternate" type="application/json+oembed" href="oembed.json" title="oEmbed">\n'


_README_PUBLISH = """tours.json        the guided tours (the viewer plays them: asset/tours.json)
paradata.json     how the model was made (inputs, capture, software, training, evaluation, ...)
metadata.jsonld   Dublin Core + Europeana EDM (JSON-LD, inline @context)
iiif-manifest.json  IIIF manifest with a 3D Scene painting model.glb (ids under --base-url)
oembed.json       the oEmbed answer for this page (linked from index.html)
"""


def site_files(asset_dir, metadata: dict, annotations: list[dict], *, up: str = "z",
               tours: list | None = None, base_url: str | None = None) -> dict[str, bytes]:
    """The published static site of an asset (``hnerf export --format web``, the platform's
    export): :func:`heritage_nerf.export.web.web_bundle_files` plus :func:`web_publish_files`,
    the page linking its oEmbed answer. ``tours``, ``base_url``: guided tours, and where the
    site will be published. Raises ExportError for bad input (as the web export does)."""
    from heritage_nerf.export.source import ExportError
    from heritage_nerf.export.web import check_annotations, up_vector, web_bundle_files

    files = web_bundle_files(asset_dir, metadata, annotations, up=up)
    try:
        files.update(web_publish_files(asset_dir, metadata, check_annotations(annotations), tours,
                                       base_url=base_url, up=up_vector(up)))
    except PublishError as e:
        raise ExportError(str(e)) from None
    files["index.html"] = files["index.html"].replace(b"</head>", OEMBED_LINK + b"</head>", 1)
    files["README.txt"] += _README_PUBLISH.encode()
    return files


def site_zip(asset_dir, metadata: dict, annotations: list[dict], *, up: str = "z",
             tours: list | None = None, base_url: str | None = None) -> bytes:
    """:func:`site_files` as deterministic zip bytes (heritage_nerf.export.web.site_zip)."""
    from heritage_nerf.export.web import site_zip as zip_site

    return zip_site(site_files(asset_dir, metadata, annotations, up=up, tours=tours, base_url=base_url))
