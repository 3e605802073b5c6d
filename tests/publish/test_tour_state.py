"""A tour step's state (publish/tour_state.py, issue 31 item 3): what it shows besides its camera
-- a measurement, a section, an overlay -- checked, the measurement named by id resolved into the
measurement itself when the platform saves the tour; a step naming a deleted measurement, a bad
section or an unknown overlay is refused with the field named and nothing is stored."""

from __future__ import annotations

import pytest
from publish_helpers import a_tour

from heritage_nerf.publish import PublishError
from heritage_nerf.publish.tour_state import check_state
from heritage_nerf.publish.tours import check_tour

SECTION = {"mode": "plane", "normal": [1, 0, 0], "offset": 0.25, "thickness": 0}


def test_state_is_checked_and_normalised():
    assert check_state(None, "s") is None  # a tour from before states: the view is left as it was
    st = check_state({"section": SECTION, "overlay": "evidence"}, "s")
    assert st == {"measurement": None, "overlay": "evidence",
                  "section": {"mode": "plane", "normal": [1.0, 0.0, 0.0], "offset": 0.25, "thickness": 0.0}}
    assert check_state({"section": {**SECTION, "mode": "off"}}, "s")["section"] is None
    # an inline measurement: its value recomputed from the points (3-4-5), the text kept
    m = check_state({"measurement": {"kind": "distance", "points": [[0, 0, 0], [3, 4, 0]], "value": 99,
                                     "text": "2.500 m", "id": "m1"}}, "s")["measurement"]
    assert m["value"] == pytest.approx(5.0) and m["text"] == "2.500 m" and m["id"] == "m1"
    for bad, field in (({"section": {**SECTION, "normal": [0, 0, 0]}}, "s.section.normal"),
                       ({"section": {**SECTION, "mode": "cut"}}, "s.section.mode"),
                       ({"section": {**SECTION, "thickness": -1}}, "s.section"),
                       ({"overlay": "heatmap"}, "s.overlay"),
                       ({"camera": 1}, "s: an object with only"),
                       ({"measurement": {"kind": "distance", "points": [[0, 0, 0]]}}, "s.measurement"),
                       ({"measurement": "m9"}, "only the platform can look up")):
        with pytest.raises(PublishError, match=field.replace(".", r"\.")):
            check_state(bad, "s")


def test_a_measurement_id_resolves_and_a_deleted_one_is_refused():
    saved = {"m1": {"kind": "angle", "points": [[1, 0, 0], [0, 0, 0], [0, 1, 0]], "plane": None, "label": "corner",
                    "value": 90.0, "unit": "degrees", "text": "90.0°"}}
    tour = a_tour()
    tour["steps"][1]["state"] = {"measurement": "m1", "section": SECTION, "overlay": None}
    m = check_tour(tour, saved)["steps"][1]["state"]["measurement"]
    assert m["id"] == "m1" and m["label"] == "corner" and m["value"] == pytest.approx(90.0) and m["text"] == "90.0°"
    tour["steps"][1]["state"]["measurement"] = "gone"
    with pytest.raises(PublishError, match=r"steps\[1\]\.state\.measurement: this project has no measurement 'gone'"):
        check_tour(tour, saved)


def test_the_platform_stores_what_the_step_showed_and_refuses_a_deleted_measurement(tmp_path):
    from fastapi.testclient import TestClient

    from heritage_nerf.server.app import create_app
    from heritage_nerf.server.config import ServerConfig

    app = create_app(ServerConfig(data_dir=tmp_path / "data"))
    with TestClient(app, base_url="http://localhost") as c:
        pid = c.post("/api/projects", json={"title": "Strip"}).json()["id"]
        mid = c.post(f"/api/projects/{pid}/measurements",
                     json={"kind": "distance", "points": [[0, 0, 0], [0, 0, 2]], "label": "height"}).json()["id"]
        tour = a_tour()
        tour["steps"][0]["state"] = {"measurement": mid, "section": SECTION, "overlay": "evidence"}
        r = c.post(f"/api/projects/{pid}/tours", json=tour)
        assert r.status_code == 200, r.text
        st = r.json()["steps"][0]["state"]
        assert st["overlay"] == "evidence" and st["section"]["offset"] == 0.25
        assert st["measurement"]["points"] == [[0, 0, 0], [0, 0, 2]] and st["measurement"]["value"] == 2.0
        assert st["measurement"]["text"] == "2 units (unscaled)"  # the API's own readout
        # the embed's tours.json carries the measurement itself: the player needs no platform
        assert c.get(f"/embed/{pid}/asset/tours.json").json()[0]["steps"][0]["state"]["measurement"]["id"] == mid
        # the measurement deleted, a tour still naming it is refused and nothing is stored
        assert c.delete(f"/api/projects/{pid}/measurements/{mid}").status_code == 200
        r = c.post(f"/api/projects/{pid}/tours", json=tour)
        assert r.status_code == 422 and f"steps[0].state.measurement: this project has no measurement '{mid}'" in r.text
        tid = c.get(f"/api/projects/{pid}/tours").json()[0]["id"]
        r = c.put(f"/api/projects/{pid}/tours/{tid}", json=tour)
        assert r.status_code == 422
        listed = c.get(f"/api/projects/{pid}/tours").json()
        assert len(listed) == 1 and listed[0]["steps"][0]["state"]["measurement"]["id"] == mid
