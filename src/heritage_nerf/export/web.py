"""A self-contained static web site of a baked asset: the built viewer, the asset, its metadata
and annotations, and an index page showing them (docs/export.md).

Layout (relative paths of :func:`web_bundle_files`)::

    index.html          the page: viewer (an iframe) + metadata + annotation list + hotspot markers
    viewer/...          the built viewer (viewer/static: index.html, app/viewer.js, app/index.css)
    asset/...           the asset files the manifest lists (manifest.json, mlp.json, pages)
    metadata.json       the metadata dict, as given
    annotations.json    the annotations, checked and normalised
    README.txt          how to serve it

The viewer takes its asset URL from the ``asset`` query parameter (web/src/main.ts), which the
index page sets to ``../asset/`` (relative to ``viewer/index.html``), so any static server works
(``python -m http.server`` in the unzipped folder). Browsers refuse ``fetch`` from ``file://``
pages, so opening index.html from disk shows the metadata and annotations but not the model.
"""

from __future__ import annotations

import html
import io
import json
import math
import re
import zipfile
from pathlib import Path

from heritage_nerf.export.source import ExportError, read_asset

VIEWER_DIR = "viewer"
ASSET_DIR = "asset"
#: The viewer's URL inside the bundle: overlays off (a museum page, not a tool), asset beside it.
VIEWER_URL = f"{VIEWER_DIR}/index.html?ui=0&asset=../{ASSET_DIR}/"
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # fixed: the same inputs give the same zip bytes


def _static_dir() -> Path:
    from heritage_nerf.viewer.server import STATIC

    if not (STATIC / "index.html").is_file():
        raise ExportError(f"the web viewer is not built ({STATIC}/index.html is missing): "
                          "run 'npm ci && npm run build' in web/")
    return STATIC


def _finite(v, n: int, where: str) -> list[float]:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise ExportError(f"{where} must be a list of {n} numbers")
    try:
        out = [float(x) for x in v]
    except (TypeError, ValueError):
        raise ExportError(f"{where} must be a list of {n} numbers") from None
    if not all(math.isfinite(x) for x in out) or any(isinstance(x, bool) for x in v):
        raise ExportError(f"{where} must be a list of {n} finite numbers")
    return out


def _camera(cam, where: str) -> dict:
    """A viewer camera ``{"c2w": [16, column-major camera-to-world, OpenGL axes], "fovY": degrees}``
    (what ``heritageViewer.getCamera()`` returns), or one given as ``{"position", "look_at"[, "up"]
    [, "fovY"]}`` (world points; up defaults to +z, fovY to 50), turned into the former."""
    if not isinstance(cam, dict):
        raise ExportError(f"{where} must be an object with c2w + fovY, or position + look_at")
    fov = float(cam.get("fovY", cam.get("fov", 50.0)))
    if not 1.0 <= fov <= 179.0:
        raise ExportError(f"{where}.fovY must be in [1, 179] degrees, not {fov}")
    if "c2w" in cam:
        return {"c2w": _finite(cam["c2w"], 16, f"{where}.c2w"), "fovY": fov}
    if "position" not in cam or "look_at" not in cam:
        raise ExportError(f"{where} needs c2w (16 numbers, column-major) or position and look_at")
    pos = _finite(cam["position"], 3, f"{where}.position")
    at = _finite(cam["look_at"], 3, f"{where}.look_at")
    up = _finite(cam.get("up", [0, 0, 1]), 3, f"{where}.up")
    back = _unit([p - a for p, a in zip(pos, at)], f"{where}: position and look_at coincide")
    right = _unit(_cross(up, back), f"{where}: up is parallel to the view direction")
    true_up = _cross(back, right)
    # column-major: the camera's x, y, z axes then its position, as three.js Matrix4.toArray()
    return {"c2w": [*right, 0.0, *true_up, 0.0, *back, 0.0, *pos, 1.0], "fovY": fov}


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _unit(v, err: str):
    n = math.sqrt(sum(x * x for x in v))
    if n < 1e-12:
        raise ExportError(err)
    return [x / n for x in v]


def check_annotations(annotations) -> list[dict]:
    """Checked copies of ``annotations``: each a dict with ``title`` (str), ``text`` (str),
    ``anchor`` ([x, y, z] world point) and optional ``camera`` (see :func:`_camera`); other keys
    are kept as they are. Raises :class:`ExportError` naming the first bad entry."""
    if annotations is None:
        return []
    if not isinstance(annotations, (list, tuple)):
        raise ExportError("annotations must be a list of {title, text, anchor[, camera]} objects")
    out = []
    for i, a in enumerate(annotations):
        where = f"annotation {i}"
        if not isinstance(a, dict):
            raise ExportError(f"{where} must be an object with title, text and anchor")
        for k in ("title", "text"):
            if not isinstance(a.get(k), str):
                raise ExportError(f"{where}: {k!r} must be a string")
        b = dict(a)
        b["anchor"] = _finite(a.get("anchor"), 3, f"{where}.anchor")
        if a.get("camera") is not None:
            b["camera"] = _camera(a["camera"], f"{where}.camera")
        out.append(b)
    return out


def _json_bytes(obj, where: str) -> bytes:
    try:
        return (json.dumps(obj, indent=2, ensure_ascii=False, allow_nan=False) + "\n").encode()
    except (TypeError, ValueError) as e:
        raise ExportError(f"{where} is not JSON-serialisable ({e})") from None


def _script_json(obj) -> str:
    # inside <script> only "</" can end the element early; "<\/" is the same JSON string
    return json.dumps(obj, ensure_ascii=False, allow_nan=False).replace("</", "<\\/")


def _meta_value(v) -> str:
    return v if isinstance(v, str) else json.dumps(v, ensure_ascii=False)


def index_html(metadata: dict, annotations: list[dict], *, up: str = "z") -> str:
    """The bundle's index page. Metadata and annotations are written into the HTML (readable with
    scripts off); the inline script places one marker per anchor over the viewer, projected with
    the viewer's camera every frame, and moves the camera to an annotation's view on click."""
    e = html.escape
    title = str(metadata.get("title") or metadata.get("name") or "3D model")
    rows = "".join(f"<dt>{e(str(k))}</dt><dd>{e(_meta_value(v))}</dd>"
                   for k, v in metadata.items() if k not in ("title", "description"))
    desc = metadata.get("description")
    items = "".join(
        f'<li class="hn-note" data-index="{i}"><button type="button" class="hn-goto">'
        f'<span class="hn-num">{i + 1}</span> {e(a["title"])}</button><p>{e(a["text"])}</p></li>'
        for i, a in enumerate(annotations))
    markers = "".join(f'<div class="hn-marker" data-index="{i}" hidden>{i + 1}</div>'
                      for i in range(len(annotations)))
    if not re.fullmatch(r"[xyz]|-?[0-9.]+,-?[0-9.]+,-?[0-9.]+", up):
        raise ExportError(f"up {up!r}: give x, y, z or three numbers 'X,Y,Z'")
    viewer = VIEWER_URL + ("" if up == "z" else f"&up={up}")
    return _PAGE.format(
        title=e(title), desc=f"<p class=\"hn-desc\">{e(str(desc))}</p>" if desc else "", rows=rows,
        items=items or '<li class="hn-empty">No annotations.</li>', markers=markers,
        viewer=e(viewer), data=_script_json(annotations), count=len(annotations))


def web_bundle_files(asset_dir, metadata: dict, annotations: list[dict], *, up: str = "z") -> dict[str, bytes]:
    """The static site of the asset in ``asset_dir`` as ``{relative POSIX path: bytes}``.

    Args:
        asset_dir: a directory written by ``hnerf bake``.
        metadata: any JSON object; ``title`` and ``description`` head the page, every other key is
            listed (strings as they are, other values as JSON).
        annotations: ``[{"title": str, "text": str, "anchor": [x, y, z] world point,
            "camera": optional viewer camera}]`` (see :func:`check_annotations`).
        up: the viewer's orbit up axis (its ``up`` URL option: ``z``, ``y`` or ``X,Y,Z``).
    The publishing files (tours, paradata, JSON-LD, IIIF, oEmbed) are added on top of this by
    :func:`heritage_nerf.publish.export.site_files`: publish sits above export, never the reverse.
    Raises: :class:`ExportError` for an unreadable asset, an unbuilt viewer or bad input.
    """
    if not isinstance(metadata, dict):
        raise ExportError("metadata must be a JSON object (a dict)")
    notes = check_annotations(annotations)
    asset = read_asset(asset_dir)
    static = _static_dir()
    files = {f"{VIEWER_DIR}/{p.relative_to(static).as_posix()}": p.read_bytes()
             for p in sorted(static.rglob("*")) if p.is_file() and not p.name.startswith(".")}
    files.update({f"{ASSET_DIR}/{name}": blob for name, blob in asset.files.items()})
    files["metadata.json"] = _json_bytes(metadata, "metadata")
    files["annotations.json"] = _json_bytes(notes, "annotations")
    files["index.html"] = index_html(metadata, notes, up=up).encode()
    files["README.txt"] = _README.encode()
    return files


def up_vector(up: str) -> tuple[float, float, float]:
    """The ``up`` option (``x``, ``y``, ``z`` or ``X,Y,Z``) as a vector."""
    axes = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
    return axes[up] if up in axes else tuple(float(v) for v in up.split(","))


def web_bundle_zip(asset_dir, metadata: dict, annotations: list[dict], *, up: str = "z") -> bytes:
    """:func:`web_bundle_files` as zip bytes (:func:`site_zip`)."""
    return site_zip(web_bundle_files(asset_dir, metadata, annotations, up=up))


def site_zip(files: dict[str, bytes]) -> bytes:
    """A site's files as zip bytes, entries at the top level of the archive (unzip into a folder
    of its own). Deterministic: sorted entries, fixed timestamps; PNGs stored, as they are
    compressed already."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name in sorted(files):
            info = zipfile.ZipInfo(name, _ZIP_TIME)
            info.compress_type = zipfile.ZIP_STORED if name.endswith(".png") else zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, files[name])
    return buf.getvalue()


_README = """\
A 3D model exported by heritage-nerf (hnerf export --format web).

Serve this folder with any static web server and open index.html, for example:

    python3 -m http.server 8000      # in this folder, then open http://127.0.0.1:8000/

Opening index.html straight from the disk (file://) shows the text but not the model: browsers
do not let a page on disk load the model files. The model needs a browser with WebGL 2.

index.html        the page: the model, its description and the annotations
viewer/           the real-time viewer (heritage-nerf, three.js)
asset/            the model (docs/asset-format.md of heritage-nerf)
metadata.json     the description, as data
annotations.json  the annotations, as data (anchor: a world point; camera: the viewer's camera)
"""

_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<style>
html, body {{ margin: 0; height: 100%; font: 15px/1.45 system-ui, sans-serif; color: #222; background: #f4f2ee; }}
.hn-page {{ display: flex; height: 100%; }}
.hn-stage {{ position: relative; flex: 1; min-width: 0; background: #000; }}
.hn-stage iframe {{ position: absolute; inset: 0; width: 100%; height: 100%; border: 0; }}
.hn-markers {{ position: absolute; inset: 0; pointer-events: none; overflow: hidden; }}
.hn-marker {{ position: absolute; width: 22px; height: 22px; margin: -11px 0 0 -11px; border-radius: 50%;
  background: #c33; color: #fff; font: 600 12px/22px system-ui, sans-serif; text-align: center;
  box-shadow: 0 0 0 2px #fff; pointer-events: auto; cursor: pointer; }}
.hn-marker.hn-active {{ background: #236; }}
aside {{ width: min(360px, 40vw); overflow-y: auto; padding: 16px 18px; box-sizing: border-box; }}
h1 {{ font-size: 20px; margin: 0 0 8px; }}
dl {{ display: grid; grid-template-columns: auto 1fr; gap: 2px 10px; margin: 12px 0; font-size: 13px; }}
dt {{ color: #666; }} dd {{ margin: 0; word-break: break-word; }}
h2 {{ font-size: 16px; margin: 18px 0 6px; }}
ol {{ list-style: none; padding: 0; margin: 0; }}
.hn-note {{ margin: 0 0 10px; }} .hn-note p {{ margin: 2px 0 0 30px; }}
.hn-goto {{ font: inherit; font-weight: 600; background: none; border: 0; padding: 0; cursor: pointer;
  text-align: left; }}
.hn-num {{ display: inline-block; width: 22px; height: 22px; border-radius: 50%; background: #c33; color: #fff;
  text-align: center; font-size: 12px; line-height: 22px; margin-right: 6px; }}
.hn-note.hn-active .hn-num {{ background: #236; }}
</style>
</head>
<body>
<div class="hn-page">
  <main class="hn-stage">
    <iframe id="hn-viewer" title="3D model" src="{viewer}" allow="fullscreen"></iframe>
    <div class="hn-markers" id="hn-markers">{markers}</div>
  </main>
  <aside>
    <h1>{title}</h1>
    {desc}
    <dl class="hn-metadata">{rows}</dl>
    <h2>Annotations ({count})</h2>
    <ol class="hn-annotations">{items}</ol>
  </aside>
</div>
<script type="application/json" id="hn-annotations">{data}</script>
<script>
(() => {{
  const notes = JSON.parse(document.getElementById('hn-annotations').textContent);
  const frame = document.getElementById('hn-viewer');
  const markers = [...document.querySelectorAll('.hn-marker')];
  const items = [...document.querySelectorAll('.hn-note')];
  const viewer = () => {{ try {{ return frame.contentWindow.heritageViewer || null; }} catch (e) {{ return null; }} }};
  // Project each anchor with the viewer's camera (column-major c2w, OpenGL axes, vertical fov).
  function place() {{
    const v = viewer();
    const w = frame.clientWidth, h = frame.clientHeight;
    let cam = null;
    try {{ cam = v && !v.error && v.viewer ? v.getCamera() : null; }} catch (e) {{ cam = null; }}
    markers.forEach((m, i) => {{
      if (!cam) {{ m.hidden = true; return; }}
      const c = cam.c2w, a = notes[i].anchor;
      const d = [a[0] - c[12], a[1] - c[13], a[2] - c[14]];
      const x = d[0] * c[0] + d[1] * c[1] + d[2] * c[2];
      const y = d[0] * c[4] + d[1] * c[5] + d[2] * c[6];
      const z = d[0] * c[8] + d[1] * c[9] + d[2] * c[10];
      const t = Math.tan(cam.fovY * Math.PI / 360);
      if (z >= 0) {{ m.hidden = true; return; }}  // behind the camera
      const px = (1 + x / (-z * t * (w / h))) * w / 2, py = (1 - y / (-z * t)) * h / 2;
      m.hidden = !(px >= 0 && px <= w && py >= 0 && py <= h);
      m.style.left = px + 'px';
      m.style.top = py + 'px';
    }});
    requestAnimationFrame(place);
  }}
  function select(i) {{
    items.forEach((el, j) => el.classList.toggle('hn-active', j === i));
    markers.forEach((el, j) => el.classList.toggle('hn-active', j === i));
    const v = viewer();
    if (notes[i].camera && v && v.viewer) v.setCamera(notes[i].camera);
    items[i].scrollIntoView({{ block: 'nearest' }});
  }}
  items.forEach((el, i) => el.querySelector('.hn-goto').addEventListener('click', () => select(i)));
  markers.forEach((el, i) => el.addEventListener('click', () => select(i)));
  requestAnimationFrame(place);
}})();
</script>
</body>
</html>
"""


# ----------------------------------------------------------------------------- measurements (issue 21)
MEASUREMENTS = "measurements.json"
"""The saved measurements in an export: ``[{kind, points, plane, label, value, unit, text, created}]``
(points in scene units, ``value`` in scene units or degrees, ``text`` the readout with the scale)."""


def with_measurements(zip_bytes: bytes, measurements: list[dict]) -> bytes:
    """``zip_bytes`` (a :func:`web_bundle_zip`) with ``measurements.json`` added at the top level."""
    for i, m in enumerate(measurements):
        if not isinstance(m, dict) or not isinstance(m.get("points"), list):
            raise ExportError(f"measurement {i} must be an object with points")
        m["points"] = [_finite(p, 3, f"measurement {i} point {j}") for j, p in enumerate(m["points"])]
    buf = io.BytesIO(zip_bytes)
    with zipfile.ZipFile(buf, "a") as z:
        info = zipfile.ZipInfo(MEASUREMENTS, _ZIP_TIME)
        info.compress_type, info.external_attr = zipfile.ZIP_DEFLATED, 0o644 << 16
        z.writestr(info, _json_bytes(measurements, "measurements"))
    return buf.getvalue()
