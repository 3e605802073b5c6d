"""Language tags a tour (or a step) may carry: an ISO 639-1 language, optionally with an ISO 3166
region or a script (``en``, ``fr-CA``, ``sr-Latn``) -- the BCP 47 subset museum texts use."""

from __future__ import annotations

import re

from heritage_nerf.publish import PublishError

# ISO 639-1: every two-letter language code.
ISO_639_1 = frozenset("""
aa ab ae af ak am an ar as av ay az ba be bg bh bi bm bn bo br bs ca ce ch co cr cs cu cv cy da de dv dz ee el
en eo es et eu fa ff fi fj fo fr fy ga gd gl gn gu gv ha he hi ho hr ht hu hy hz ia id ie ig ii ik io is it iu
ja jv ka kg ki kj kk kl km kn ko kr ks ku kv kw ky la lb lg li ln lo lt lu lv mg mh mi mk ml mn mr ms mt my na
nb nd ne ng nl nn no nr nv ny oc oj om or os pa pi pl ps pt qu rm rn ro ru rw sa sc sd se sg si sk sl sm sn so
sq sr ss st su sv sw ta te tg th ti tk tl tn to tr ts tt tw ty ug uk ur uz ve vi vo wa wo xh yi yo za zh zu
""".split())
_TAG = re.compile(r"(?P<lang>[a-z]{2})(?:-(?P<script>[A-Z][a-z]{3}))?(?:-(?P<region>[A-Z]{2}|[0-9]{3}))?")


def check_language(tag, where: str = "lang") -> str:
    """``tag`` normalised (``EN-gb`` -> ``en-GB``); raises :class:`PublishError` naming ``where``
    for anything that is not a known language with an optional script and region."""
    if not isinstance(tag, str) or not tag.strip():
        raise PublishError(f"{where}: give a language tag such as 'en' or 'fr-CA'")
    parts = tag.strip().replace("_", "-").split("-")
    norm = "-".join([parts[0].lower()] + [p.title() if len(p) == 4 else p.upper() for p in parts[1:]])
    m = _TAG.fullmatch(norm)
    if not m or m["lang"] not in ISO_639_1:
        raise PublishError(f"{where}: unknown language {tag[:40]!r}: use a two-letter ISO 639-1 code "
                           "('en', 'fr', 'ar', ...), optionally with a region ('pt-BR') or script ('sr-Latn')")
    return norm
