"""JSON-LD (expanded offline with pyld, with its DC / EDM properties), the IIIF manifest (the
vendored IIIF schemas), the camera rotation it writes, and licence / language checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from iiif_schema import v3_errors, v4_errors
from publish_helpers import META, a_tour

from heritage_nerf.export.mobilenerf import up_rotation
from heritage_nerf.export.web import check_annotations
from heritage_nerf.publish import PublishError
from heritage_nerf.publish.iiif import camera_in_scene, euler_xyz, iiif_manifest
from heritage_nerf.publish.languages import check_language
from heritage_nerf.publish.licences import licence_uri
from heritage_nerf.publish.metadata import expand_offline, metadata_jsonld
from heritage_nerf.publish.tours import check_tour

DC, DCT, EDM = "http://purl.org/dc/elements/1.1/", "http://purl.org/dc/terms/", "http://www.europeana.eu/schemas/edm/"
NOTES = [{"title": "Bucket", "text": "The front bucket.", "anchor": [0.0, -0.6, 0.1]}]


def test_jsonld_expands_offline_with_dc_and_edm():
    meta = {**META, "licence": "CC BY 4.0", "identifier": "INV-42"}
    doc = metadata_jsonld(meta, pid="0123456789abcdef", base="http://museum.example/")
    nodes = {n["@id"]: n for n in expand_offline(doc)}
    cho = nodes["http://museum.example/projects/0123456789abcdef#object"]
    assert cho["@type"] == [EDM + "ProvidedCHO"]
    assert cho[DC + "title"] == [{"@value": "Lego bulldozer", "@language": "en"}]
    assert cho[DC + "creator"][0]["@value"] == "heritage-nerf tests" and cho[DC + "date"] == [{"@value": "2020"}]
    assert cho[DCT + "spatial"][0]["@value"] == "Blender studio"
    assert cho[EDM + "hasMet"][0]["@value"] == "NeRF researchers"
    assert cho[DC + "identifier"] == [{"@value": "INV-42"}] and cho[EDM + "type"] == [{"@value": "3D"}]
    agg = nodes["http://museum.example/projects/0123456789abcdef#aggregation"]
    assert agg[EDM + "rights"] == [{"@id": "http://creativecommons.org/licenses/by/4.0/"}]
    assert agg[EDM + "isShownBy"] == [{"@id": "http://museum.example/embed/0123456789abcdef/?ui=0&embed=1"}]
    service = nodes["http://museum.example/oembed"]
    assert service[DCT + "conformsTo"] == [{"@id": "https://oembed.com/"}]


def test_jsonld_refuses_remote_context_and_needs_a_licence():
    with pytest.raises(PublishError, match="remote context"):
        expand_offline({"@context": "http://example.org/context.jsonld", "name": "x"})
    with pytest.raises(PublishError, match="no licence"):
        metadata_jsonld(META, pid="0123456789abcdef")
    with pytest.raises(PublishError, match="unknown licence"):
        metadata_jsonld({**META, "licence": "all mine"}, pid="0123456789abcdef")


@pytest.mark.parametrize("value, uri", [
    ("CC BY-SA 4.0", "http://creativecommons.org/licenses/by-sa/4.0/"),
    ("cc-by-nc-4.0", "http://creativecommons.org/licenses/by-nc/4.0/"),
    ("https://rightsstatements.org/vocab/InC/1.0", "http://rightsstatements.org/vocab/InC/1.0/"),
    ("CC0 1.0", "http://creativecommons.org/publicdomain/zero/1.0/")])
def test_licence_picker_values(value, uri):
    assert licence_uri(value) == uri


def test_languages():
    assert check_language("EN-gb") == "en-GB" and check_language("sr-latn") == "sr-Latn"
    for bad in ("xx", "english", "en-GBR", ""):
        with pytest.raises(PublishError):
            check_language(bad)


def _manifest(up=(0, 0, 1)):
    meta = {**META, "licence": "CC BY 4.0"}
    return iiif_manifest(meta, pid="0123456789abcdef", base="http://museum.example/",
                         glb_url="http://museum.example/model.glb", tours=[check_tour(a_tour())],
                         annotations=check_annotations(NOTES), up=up)


def test_iiif_manifest_validates_against_the_iiif_schemas():
    m = _manifest()
    assert v4_errors(m) == []
    for key, definition in (("label", "lngString"), ("summary", "lngString"), ("metadata", "metadata"),
                            ("rights", "rights"), ("requiredStatement", "keyValueString")):
        assert v3_errors(m[key], definition) == [], key
    scene = m["items"][0]
    painting = scene["items"][0]["items"]
    assert painting[0]["body"] == {"id": "http://museum.example/model.glb", "type": "Model",
                                   "format": "model/gltf-binary"}
    cams = [a["body"]["source"] for a in painting[1:]]
    assert [c["type"] for c in cams] == ["PerspectiveCamera"] * 3 and cams[0]["fieldOfView"] == 40.0
    note = scene["annotations"][0]["items"][0]
    sel = note["target"]["selector"][0]  # (x, y, z) z-up -> glTF (x, z, -y)
    assert (sel["x"], sel["y"], sel["z"]) == (0.0, 0.1, 0.6) and note["motivation"] == ["commenting"]
    broken = {**m, "items": [{**scene, "id": "not a uri"}]}
    assert v4_errors(broken), "the schema must catch a bad id"


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_camera_rotation_recomposes():
    assert euler_xyz(np.eye(3)) == (0.0, 0.0, 0.0)
    assert euler_xyz(_rz(math.pi / 2)) == (0.0, 0.0, 90.0)  # hand value: a quarter turn about z
    cam = check_tour(a_tour())["steps"][0]["camera"]
    pos, (x, y, z) = camera_in_scene(cam, up_rotation((0, 0, 1)))
    r = _rz(math.radians(z)) @ _ry(math.radians(y)) @ _rx(math.radians(x))
    c2w = np.asarray(cam["c2w"]).reshape(4, 4).T
    assert np.allclose(r, up_rotation((0, 0, 1)) @ c2w[:3, :3], atol=1e-6)
    assert np.allclose(pos, [3.0, 2.0, 3.0])  # (3, -3, 2) z-up -> (3, 2, 3) y-up


@pytest.mark.parametrize("change, message", [
    (lambda t: t["steps"][1].pop("camera"), "needs a camera"),
    (lambda t: t["steps"][0].update(lang="klingon"), "unknown language"),
    (lambda t: t.update(lang="zz"), "unknown language"),
    (lambda t: t.update(steps=[]), "at least one step"),
    (lambda t: t["steps"][2].update(title=""), "title is empty"),
    (lambda t: t["steps"][0].update(image="javascript:alert(1)"), "only http"),
    (lambda t: t["steps"][0].update(camera={"c2w": [1, 2, 3]}), "16 numbers")])
def test_bad_tours_are_refused(change, message):
    t = a_tour()
    change(t)
    with pytest.raises(PublishError, match=message):
        check_tour(t)


def test_free_text_licence_is_kept_as_text_where_a_licence_is_not_required():
    meta = {**META, "licence": "All rights reserved by the museum"}
    nodes = expand_offline(metadata_jsonld(meta, pid="0123456789abcdef", require_licence=False), "http://x/")
    cho = next(n for n in nodes if n["@type"] == [EDM + "ProvidedCHO"])
    assert cho[DC + "rights"][0]["@value"] == "All rights reserved by the museum"
    assert not any(EDM + "rights" in n for n in nodes)
    m = iiif_manifest(meta, pid="0123456789abcdef", base="http://x/", glb_url="http://x/m.glb", tours=[],
                      annotations=[])
    assert "rights" not in m and v4_errors(m) == []
