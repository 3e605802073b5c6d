"""The rights statements a publication may carry: the Creative Commons licences and public-domain
tools, and the RightsStatements.org statements (Europeana accepts exactly these as
``edm:rights``). A project stores the statement's URI; the picker shows the label."""

from __future__ import annotations

from heritage_nerf.publish import PublishError

_CC = "http://creativecommons.org/licenses/{}/4.0/"
_RS = "http://rightsstatements.org/vocab/{}/1.0/"

#: ``(uri, short label, long label)``, in the order the picker shows them.
LICENCES: list[tuple[str, str, str]] = [
    ("http://creativecommons.org/publicdomain/zero/1.0/", "CC0 1.0", "No rights reserved (public domain dedication)"),
    ("http://creativecommons.org/publicdomain/mark/1.0/", "PDM 1.0", "Public Domain Mark (no known copyright)"),
    (_CC.format("by"), "CC BY 4.0", "Attribution"),
    (_CC.format("by-sa"), "CC BY-SA 4.0", "Attribution-ShareAlike"),
    (_CC.format("by-nd"), "CC BY-ND 4.0", "Attribution-NoDerivatives"),
    (_CC.format("by-nc"), "CC BY-NC 4.0", "Attribution-NonCommercial"),
    (_CC.format("by-nc-sa"), "CC BY-NC-SA 4.0", "Attribution-NonCommercial-ShareAlike"),
    (_CC.format("by-nc-nd"), "CC BY-NC-ND 4.0", "Attribution-NonCommercial-NoDerivatives"),
    (_RS.format("InC"), "InC", "In Copyright"),
    (_RS.format("InC-EDU"), "InC-EDU", "In Copyright - Educational Use Permitted"),
    (_RS.format("InC-OW-EU"), "InC-OW-EU", "In Copyright - EU Orphan Work"),
    (_RS.format("InC-NC"), "InC-NC", "In Copyright - Non-Commercial Use Permitted"),
    (_RS.format("InC-RUU"), "InC-RUU", "In Copyright - Rights-holder(s) Unlocatable or Unidentifiable"),
    (_RS.format("NoC-CR"), "NoC-CR", "No Copyright - Contractual Restrictions"),
    (_RS.format("NoC-NC"), "NoC-NC", "No Copyright - Non-Commercial Use Only"),
    (_RS.format("NoC-OKLR"), "NoC-OKLR", "No Copyright - Other Known Legal Restrictions"),
    (_RS.format("NoC-US"), "NoC-US", "No Copyright - United States"),
    (_RS.format("CNE"), "CNE", "Copyright Not Evaluated"),
    (_RS.format("UND"), "UND", "Copyright Undetermined"),
    (_RS.format("NKC"), "NKC", "No Known Copyright"),
]
_BY_URI = {u: (s, lbl) for u, s, lbl in LICENCES}
_BY_SHORT = {s.lower().replace(" ", "-"): u for u, s, _ in LICENCES}


def licence_uri(value: str | None) -> str:
    """The statement URI for ``value`` (a URI of :data:`LICENCES`, with or without ``https`` and the
    final slash, or a short label such as ``CC BY 4.0`` / ``CC-BY-4.0`` / ``InC``).

    Raises: :class:`PublishError` for an empty or unknown value, naming the accepted ones."""
    v = (value or "").strip()
    if not v:
        raise PublishError("no licence: choose one (a Creative Commons licence or a RightsStatements.org "
                           "statement) before publishing")
    if v.startswith(("http://", "https://")):
        u = "http://" + v.split("://", 1)[1].rstrip("/") + "/"
        if u in _BY_URI:
            return u
    elif v.lower().replace(" ", "-") in _BY_SHORT:
        return _BY_SHORT[v.lower().replace(" ", "-")]
    raise PublishError(f"unknown licence {v[:80]!r}: use one of " + ", ".join(s for _, s, _ in LICENCES)
                       + " (or its URI)")


def known_licence(value: str | None) -> str | None:
    """The statement URI of ``value`` when it is one of :data:`LICENCES`, else None (free text,
    such as an old project's "all rights reserved", is kept as text by the callers)."""
    try:
        return licence_uri(value)
    except PublishError:
        return None


def licence_label(uri: str) -> str:
    """``"CC BY 4.0 (Attribution)"`` for a statement URI of :data:`LICENCES`."""
    short, long = _BY_URI[licence_uri(uri)]
    return f"{short} ({long})"
