"""The publishing routes on a platform app: tours, licence and publish, paradata, JSON-LD, IIIF,
oEmbed, the embeddable viewer; bad input is a 4xx with a message and changes nothing."""

from __future__ import annotations

import json

from iiif_schema import v4_errors
from publish_helpers import a_tour

from heritage_nerf.publish.metadata import expand_offline


def test_tours_round_trip_and_bad_tours_change_nothing(platform_app):
    client, store, pid = platform_app
    r = client.post(f"/api/projects/{pid}/tours", json=a_tour())
    assert r.status_code == 200, r.text
    tour = r.json()
    assert [s["title"] for s in tour["steps"]] == ["Step 1", "Step 2", "Step 3"]
    assert len(tour["steps"][0]["camera"]["c2w"]) == 16
    bad = a_tour()
    del bad["steps"][1]["camera"]
    r = client.post(f"/api/projects/{pid}/tours", json=bad)
    assert r.status_code == 422 and "steps[1].camera" in r.json()["detail"] and "camera" in r.json()["detail"]
    bad = a_tour()
    bad["lang"] = "xx"
    r = client.put(f"/api/projects/{pid}/tours/{tour['id']}", json=bad)
    assert r.status_code == 422 and "unknown language" in r.json()["detail"]
    listed = client.get(f"/api/projects/{pid}/tours").json()
    assert len(listed) == 1 and listed[0]["lang"] == "en" and listed[0]["updated"] == tour["updated"]
    assert client.get(f"/embed/{pid}/asset/tours.json").json()[0]["steps"][2]["title"] == "Step 3"


def test_publishing_needs_a_licence(platform_app):
    client, store, pid = platform_app
    r = client.post(f"/api/projects/{pid}/publish")
    assert r.status_code == 409 and "licence" in r.json()["detail"]
    assert client.get(f"/api/projects/{pid}/metadata.jsonld").status_code == 409
    r = client.put(f"/api/projects/{pid}/publication", json={"licence": "my own terms"})
    assert r.status_code == 422 and "unknown licence" in r.json()["detail"]
    assert store.publication(pid) is None  # nothing stored
    r = client.put(f"/api/projects/{pid}/publication", json={"licence": "CC BY-NC 4.0", "identifier": "INV-7"})
    assert r.status_code == 200 and r.json()["licence"] == "http://creativecommons.org/licenses/by-nc/4.0/"
    r = client.post(f"/api/projects/{pid}/publish")
    assert r.status_code == 200 and r.json()["published"] > 0
    doc = client.get(r.json()["links"]["metadata"])
    assert doc.headers["content-type"].startswith("application/ld+json")
    nodes = expand_offline(doc.json())
    assert any(n.get("http://purl.org/dc/elements/1.1/identifier") == [{"@value": "INV-7"}] for n in nodes)
    assert len(client.get("/api/licences").json()) >= 20


def test_paradata_and_iiif_routes(platform_app):
    client, store, pid = platform_app
    client.post(f"/api/projects/{pid}/tours", json=a_tour())
    client.put(f"/api/projects/{pid}/publication", json={"licence": "CC0 1.0"})
    p = client.get(f"/api/projects/{pid}/paradata.json").json()
    assert {"inputs", "capture", "software", "training", "evaluation", "scale", "transforms"} <= set(p)
    assert p["training"]["steps"] == 150 and len(p["inputs"]) == 135
    m = client.get(f"/api/projects/{pid}/iiif/manifest.json").json()
    assert v4_errors(m) == [] and m["rights"] == "http://creativecommons.org/publicdomain/zero/1.0/"
    glb = client.get(f"/api/projects/{pid}/model.glb")
    assert glb.status_code == 200 and glb.content[:4] == b"glTF"


def test_oembed_follows_the_spec(platform_app):
    client, store, pid = platform_app
    url = f"http://localhost/#/projects/{pid}/viewer"
    r = client.get("/oembed", params={"url": url, "maxwidth": 400})
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/json")
    o = r.json()
    assert o["type"] == "rich" and o["version"] == "1.0" and o["title"] == "Lego bulldozer"
    assert (o["width"], o["height"]) == (400, 300)  # 800 x 600 scaled into maxwidth
    assert f'src="http://localhost/embed/{pid}/?ui=0&amp;embed=1"' in o["html"] and o["html"].startswith("<iframe")
    for bad, status, words in ((f"http://elsewhere.example/#/projects/{pid}", 404, "not on this server"),
                               ("http://localhost/#/projects/ffffffffffffffff/viewer", 404, "does not exist"),
                               ("http://localhost/#/nothing", 404, "not a project page"), ("", 400, "url"),
                               ("http://[", 400, "not a valid URL")):  # a 500 the reliability fuzzer found
        r = client.get("/oembed", params={"url": bad})
        assert r.status_code == status and words in r.json()["detail"], (bad, r.text)
    assert client.get("/oembed", params={"url": url, "format": "xml"}).status_code == 501
    page = client.get(f"/embed/{pid}/", params={"ui": 0, "embed": 1})
    assert page.status_code == 200 and "x-frame-options" not in page.headers
    assert page.headers["content-security-policy"] == "frame-ancestors *"
    assert client.get(f"/embed/{pid}/asset/manifest.json").json()["format"] == "heritage-nerf-asset"


def test_uploads_are_the_inputs_and_the_archive_validates(platform_app, tmp_path):
    import hashlib
    import io
    import zipfile

    import bagit
    from PIL import Image

    client, store, pid = platform_app
    data = client.app.state.platform.cfg.data_dir
    (data / "projects" / pid / "uploads").mkdir(parents=True)
    photo = data / "projects" / pid / "uploads" / "img-1.jpg"
    exif = Image.Exif()
    exif[271], exif[272] = "Nikon", "D850"
    Image.new("RGB", (40, 30), (90, 120, 60)).save(photo, exif=exif)
    store.add_uploads(pid, [{"id": "u1", "kind": "image", "name": "statue-01.jpg",
                             "path": f"projects/{pid}/uploads/img-1.jpg", "bytes": photo.stat().st_size, "info": {}}])
    client.post(f"/api/projects/{pid}/tours", json=a_tour())
    m = client.post(f"/api/projects/{pid}/measurements",
                    json={"kind": "distance", "points": [[0, 0, 0], [0.3, 0.4, 0]], "label": "bucket"})
    assert m.status_code == 200, m.text
    p = client.get(f"/api/projects/{pid}/paradata.json").json()
    assert [i["name"] for i in p["inputs"]] == ["statue-01.jpg"]
    assert p["inputs"][0]["sha256"] == hashlib.sha256(photo.read_bytes()).hexdigest()
    assert p["inputs"][0]["exif"]["model"] == "D850"
    r = client.get(f"/api/projects/{pid}/archive.zip")
    assert r.status_code == 200, r.text
    zipfile.ZipFile(io.BytesIO(r.content)).extractall(tmp_path)
    bag = tmp_path / f"heritage-{pid}-archive"
    bagit.Bag(str(bag)).validate()
    assert (bag / "data" / "photos" / "statue-01.jpg").read_bytes() == photo.read_bytes()
    assert json.loads((bag / "data" / "tours.json").read_text())[0]["title"] == "Around the bulldozer"
    saved = json.loads((bag / "data" / "measurements.json").read_text())  # the measurement is archived
    assert [(x["label"], round(x["value"], 6)) for x in saved] == [("bucket", 0.5)]
