"""A project's heritage metadata as Dublin Core + Europeana EDM in JSON-LD.

The document is an EDM record: the object itself (``edm:ProvidedCHO``: title, description,
creator, date, place, the community it belongs to, identifier), the aggregation that publishes it
(``ore:Aggregation``: ``edm:rights`` from the licence picker, ``edm:isShownAt`` the project page,
``edm:isShownBy`` the embeddable viewer) and that viewer as a ``edm:WebResource`` with its oEmbed
service (``svcs:has_service``, ``dcterms:conformsTo`` https://oembed.com/), as Europeana's 3D
profile asks. The ``@context`` is inline, so the file expands with no network
(:func:`expand_offline` proves it with pyld and a loader that refuses every fetch).

``base`` is where the project is published (``https://host/``): the server knows its own; a
static export is given one (``--base-url``) or writes links relative to its own folder.
"""

from __future__ import annotations

import json

from heritage_nerf.publish import PublishError
from heritage_nerf.publish.licences import known_licence, licence_uri

CONTEXT = {
    "dc": "http://purl.org/dc/elements/1.1/",
    "dcterms": "http://purl.org/dc/terms/",
    "edm": "http://www.europeana.eu/schemas/edm/",
    "ore": "http://www.openarchives.org/ore/terms/",
    "svcs": "http://rdfs.org/sioc/services#",
    "doap": "http://usefulinc.com/ns/doap#",
    "crm": "http://www.cidoc-crm.org/cidoc-crm/",
    "crmdig": "http://www.ics.forth.gr/isl/CRMdig/",
    "edm:rights": {"@type": "@id"},
    "edm:isShownAt": {"@type": "@id"},
    "edm:isShownBy": {"@type": "@id"},
    "edm:aggregatedCHO": {"@type": "@id"},
    "edm:hasView": {"@type": "@id"},
    "svcs:has_service": {"@type": "@id"},
    "dcterms:conformsTo": {"@type": "@id"},
    "doap:implements": {"@type": "@id"},
    "dcterms:isReferencedBy": {"@type": "@id"},
}
"""The inline ``@context``: prefixes, and which properties hold links (``@id``) not strings."""

OEMBED_SPEC = "https://oembed.com/"


def _text(meta: dict, key: str) -> str:
    v = meta.get(key)
    return v.strip() if isinstance(v, str) else ""


def metadata_jsonld(meta: dict, *, pid: str, base: str = "", lang: str = "en", require_licence: bool = True) -> dict:
    """The EDM record of a project as a JSON-LD document (a dict).

    Args:
        meta: the project's fields (``title``, ``object``, ``description``, ``creator``, ``date``,
            ``place``, ``community``, ``licence``, optional ``identifier``).
        pid: the project's id (the record's identifier when ``identifier`` is empty).
        base: the URL the project's pages live under, ending in ``/`` (empty: relative links).
        lang: the language of the free text (BCP 47).
        require_licence: refuse a project without a licence (publishing needs one).
    Raises: :class:`PublishError` for a missing or unknown licence, or an empty title.
    """
    title = _text(meta, "title") or _text(meta, "object")
    if not title:
        raise PublishError("the project has no title: give it one (the title field) before publishing")
    rights = licence_uri(meta.get("licence")) if require_licence else known_licence(meta.get("licence"))
    if base and not base.endswith("/"):
        base += "/"
    page = f"{base}#/projects/{pid}/viewer" if base else "index.html"
    embed = f"{base}embed/{pid}/?ui=0&embed=1" if base else "viewer/index.html?ui=0&embed=1&asset=../asset/"
    cho = {"@id": f"{base}projects/{pid}#object" if base else "#object", "@type": "edm:ProvidedCHO",
           "dc:title": {"@value": title, "@language": lang}, "dc:identifier": _text(meta, "identifier") or pid,
           "dc:type": {"@value": "3D model of a cultural heritage object", "@language": "en"}, "edm:type": "3D"}
    for key, prop in (("description", "dc:description"), ("object", "dc:subject"), ("creator", "dc:creator"),
                      ("date", "dc:date"), ("place", "dcterms:spatial"), ("community", "edm:hasMet")):
        if _text(meta, key) and not (key == "object" and _text(meta, "object") == title):
            val = _text(meta, key)
            cho[prop] = val if key == "date" else {"@value": val, "@language": lang}
    view = {"@id": embed, "@type": "edm:WebResource", "dc:format": "text/html",
            "svcs:has_service": f"{base}oembed" if base else "oembed.json"}
    service = {"@id": view["svcs:has_service"], "@type": "svcs:Service",
               "dcterms:conformsTo": OEMBED_SPEC, "doap:implements": OEMBED_SPEC}
    agg = {"@id": f"{base}projects/{pid}#aggregation" if base else "#aggregation", "@type": "ore:Aggregation",
           "edm:aggregatedCHO": cho["@id"], "edm:isShownAt": page, "edm:isShownBy": embed,
           "edm:dataProvider": _text(meta, "creator") or "heritage-nerf", "edm:provider": "heritage-nerf",
           "dcterms:isReferencedBy": f"{base}api/projects/{pid}/iiif/manifest.json" if base else "iiif-manifest.json"}
    if rights:
        agg["edm:rights"] = rights
        view["edm:rights"] = {"@id": rights}
    elif _text(meta, "licence"):  # free text, not a statement Europeana takes: kept as it is
        cho["dc:rights"] = {"@value": _text(meta, "licence"), "@language": lang}
    return {"@context": CONTEXT, "@graph": [cho, agg, view, service]}


def _no_fetch(url, options=None):
    raise PublishError(f"the JSON-LD asks for a remote document ({url}); its @context must be inline")


def expand_offline(doc: dict, base: str = "") -> list:
    """``doc`` expanded by pyld with every remote load refused: the proof that it stands alone.

    Raises: :class:`PublishError` when it cannot be expanded (bad JSON-LD or a remote context)."""
    from pyld import jsonld

    try:
        return jsonld.expand(json.loads(json.dumps(doc)), {"documentLoader": _no_fetch, "base": base or None})
    except jsonld.JsonLdError as e:
        raise PublishError(f"the metadata is not valid JSON-LD: {e}") from None
