"""Route: the public page of a published project (``/p/{pid}``): its title, description, licence,
credits and the embeddable viewer, with links to its open documents (IIIF, JSON-LD, glb, paradata).

Plain HTML built on the server, every value escaped, no script (the viewer runs in its iframe,
``/embed/{pid}/``), so the page policy (CSP) holds. Who may open it -- anyone while the project is
published -- is decided by server/access.py before this runs; the photos only when the project
was published with them (the licence form's choice), and then as a link.
"""

from __future__ import annotations

from html import escape

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from heritage_nerf.server.deps import base_url, platform_of, project_or_404

router = APIRouter()
CREDITS = (("creator", "Made by"), ("community", "Community"), ("object", "Object"), ("place", "Place"),
           ("date", "Date"))
"""The project fields the page credits, with their labels, in this order."""


def public_page_html(meta: dict, pub: dict, pid: str, base: str) -> str:
    """The page of project ``pid`` (``meta``: its fields; ``pub``: its publication record)."""
    from heritage_nerf.publish.licences import known_licence, licence_label

    title = escape(str(meta.get("title") or meta.get("object") or "3D model"))
    uri = known_licence(pub.get("licence")) or ""
    licence = (f'<a rel="license" href="{escape(uri)}">{escape(licence_label(uri))}</a>' if uri
               else escape(str(pub.get("licence") or "")))
    credits = "".join(f"<dt>{label}</dt><dd>{escape(str(meta[k]))}</dd>" for k, label in CREDITS
                      if isinstance(meta.get(k), str) and meta[k].strip())
    if pub.get("identifier"):
        credits += f"<dt>Identifier</dt><dd>{escape(pub['identifier'])}</dd>"
    desc = "".join(f"<p>{escape(par)}</p>" for par in str(meta.get("description") or "").split("\n\n") if par.strip())
    api = f"{base}api/projects/{pid}/"
    page = f"{base}p/{pid}"
    links = (f'<a href="{api}iiif/manifest.json">IIIF manifest</a> · <a href="{api}metadata.jsonld">metadata '
             f'(JSON-LD)</a> · <a href="{api}model.glb">model (glTF)</a> · <a href="{api}paradata.json">how it was '
             f'made (paradata)</a>')
    if pub.get("photos"):
        links += f' · <a class="photos" href="{api}views">the photos of the capture</a> (each at views/N/photo)'
    return f"""<!doctype html><html lang="{escape(str(pub.get('lang') or 'en'))}"><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1"><title>{title}</title>
<link rel="alternate" type="application/json+oembed" href="{base}oembed?url={escape(page)}" title="{title}">
<body style="font-family:sans-serif;max-width:60em;margin:2em auto;padding:0 1em">
<main><h1>{title}</h1>
<iframe class="viewer" src="{base}embed/{pid}/?embed=1" title="{title}: 3D viewer" allow="fullscreen"
 style="width:100%;aspect-ratio:4/3;border:0;background:#222"></iframe>
{desc}<dl class="credits">{credits}<dt>Licence</dt><dd class="licence">{licence}</dd></dl>
<p class="documents">{links}</p></main></body></html>"""


@router.get("/p/{pid}", response_class=HTMLResponse, include_in_schema=False)
def public_page(pid: str, request: Request):
    """The public page of a published project (404 for any other, as if it did not exist)."""
    from heritage_nerf.publish.records import project_meta

    project_or_404(request, pid)
    store = platform_of(request).store
    return HTMLResponse(public_page_html(project_meta(store, pid), store.publication(pid) or {}, pid,
                                         base_url(request)), headers={"Cache-Control": "no-cache"})
