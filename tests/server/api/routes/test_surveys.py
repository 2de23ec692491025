"""POST /v1/surveys and GET /v1/fingerprints/cells: survey walks teach per-cell
fingerprints (issue 13 §3); the served document equals the in-process computation."""

from __future__ import annotations

import uuid
from datetime import timedelta
from typing import Any

import numpy as np
import pytest

from oil.eval.mall import MallConfig, fingerprint_args
from oil.fingerprint.cells import (
    CellFingerprints,
    area_cells,
    fit_cell_fingerprints,
    place_scans,
)
from oil.matching.emission import EmissionParams, fit_emission
from oil.matching.wifi import CellWiFiModel
from oil.routes.build import build_route_network
from tests.server.conftest import T0, iso

AP_W, AP_E = "aa:bb:cc:00:00:01", "aa:bb:cc:00:00:02"


def walk_scans(seed: int, n: int = 12) -> list[tuple[tuple[str, ...], np.ndarray, float]]:
    """A walk along floor 1's corridor (y = 5, x 0.5 -> 11.5 over 11 s): one scan a
    second, the west AP fading and the east one growing, with some noise."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        x = 0.5 + i * 11.0 / (n - 1)
        rssi = np.array([-40.0 - 3 * x, -76.0 + 3 * x]) + rng.normal(0, 1.0, 2).round(1)
        out.append(((AP_W, AP_E), rssi, float(i)))
    return out


WAY_T = np.array([0.0, 11.0])
WAY_XY = np.array([[0.5, 5.0], [11.5, 5.0]])


def survey_body(
    seed: int, *, sid: uuid.UUID | None = None, floor: str = "1", ages: bool = False
) -> dict[str, Any]:
    t0 = T0 + timedelta(minutes=seed)
    return {
        "id": str(sid or uuid.uuid4()),
        "building": "tiny",
        "floor": floor,
        "device": {"client_id": "surveyor", "model": "Pixel 7"},
        "waypoints": [
            {"time": iso(t0 + timedelta(seconds=float(t))), "x": float(x), "y": float(y)}
            for t, (x, y) in zip(WAY_T, WAY_XY, strict=True)
        ],
        "scans": [
            {
                "id": str(uuid.uuid5(uuid.NAMESPACE_OID, f"{seed}-{i}")),
                "timestamp": iso(t0 + timedelta(seconds=h + (0.5 if ages else 0.0))),
                "readings": [
                    {"bssid": b, "rssi": float(r), **({"age": 0.5} if ages else {})}
                    for b, r in zip(bssids, rssi, strict=True)
                ],
            }
            for i, (bssids, rssi, h) in enumerate(walk_scans(seed))
        ],
    }


@pytest.fixture
def post_survey(app_client, user_token, auth):
    def _post(body: dict[str, Any], token: str | None = None):
        return app_client.post("/v1/surveys", json=body, headers=auth(token or user_token))

    return _post


def built(app) -> int:
    """Run the app's cell builder to completion in this thread (waiting for a build its
    background thread has claimed: a mall floor's takes tens of seconds under load)."""
    return int(app.state.cell_builder.drain(timeout=600))


def get_cells(app_client, auth, token, etag: str | None = None, compact: bool = False, **params):
    headers = auth(token)
    if etag:
        headers["If-None-Match"] = etag
    if compact:
        headers["Accept"] = "application/vnd.oil.cell-fingerprints.v2+json"
    params = {"building": "tiny", "floor": "1", **params}
    return app_client.get("/v1/fingerprints/cells", params=params, headers=headers)


def in_process(building, seeds) -> CellFingerprints:
    """What oil/eval/mall.py computes on the same walks with MallConfig's defaults."""
    net = build_route_network(building)
    cells = area_cells(net, building.floors[0], spacing=1.5, radius=6.0)
    placed = place_scans([(walk_scans(s), WAY_T, WAY_XY) for s in seeds], min_readings=5)
    fp = fit_cell_fingerprints(cells, placed, **fingerprint_args(MallConfig()))
    return CellFingerprints.from_wire(fp.to_wire())  # the wire's 0.1 dB


def in_process_emission(building, seeds) -> EmissionParams:
    """The WiFi emission's parameters oil/eval/mall.py fits on the same walks."""
    cells = area_cells(build_route_network(building), building.floors[0], spacing=1.5, radius=6.0)
    walks = [(walk_scans(s), WAY_T, WAY_XY) for s in seeds]
    args = fingerprint_args(MallConfig())
    return fit_emission(cells, walks, bandwidth=args["bandwidth"],
                        prior_weight=args["prior_weight"], prior=args["prior"])  # fmt: skip


def assert_same(served: CellFingerprints, ref: CellFingerprints) -> None:
    assert served.ap_ids == ref.ap_ids
    np.testing.assert_allclose(served.xy, ref.xy, atol=1e-3)
    np.testing.assert_allclose(served.weight, ref.weight, atol=1e-4)
    np.testing.assert_allclose(served.mu, ref.mu, atol=0.1 + 1e-4)


def test_survey_round_trip_equals_in_process(
    imported, post_survey, app, app_client, auth, user_token, tiny_building
):
    r = get_cells(app_client, auth, user_token)
    assert r.status_code == 404 and r.json()["field"] == "query.floor"
    for seed in (1, 2, 3):
        r = post_survey(survey_body(seed, ages=seed == 2))
        assert r.status_code == 201, r.text
        out = r.json()
        assert out["placed_scans"] == 12 and out["scan_count"] == 12 and out["waypoints"] == 2
        assert out["floor_surveys"] == seed and r.headers["Idempotent-Replayed"] == "false"
    built(app)
    r = get_cells(app_client, auth, user_token)
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["kind"] == "cell_fingerprints" and doc["surveys"] == 3 and doc["scans"] == 36
    assert doc["grid"] == {"kind": "area", "spacing": 1.5, "radius": 6.0}
    served = CellFingerprints.from_wire(doc)
    assert served.path_loss is None  # the default prior (OIL_CELLS_PRIOR): the floor mean
    assert_same(served, in_process(tiny_building, (1, 2, 3)))
    emission = EmissionParams.from_wire(doc["emission"])
    assert emission == in_process_emission(tiny_building, (1, 2, 3))
    assert emission.fitted == "held_out" and emission.walks == 3
    assert (emission.beta, emission.eps) != (EmissionParams().beta, EmissionParams().eps)
    rc = get_cells(app_client, auth, user_token, compact=True)
    assert rc.json()["wire"] == 2 and rc.json()["emission"] == doc["emission"]
    # the device-side model takes them: a scan heard at the east end lands there
    model = CellWiFiModel(served)
    xy = model.positions(model.sq_distance(model.batch([((AP_W, AP_E), np.array([-73.0, -43.0]))])))
    assert xy[0, 0] > 8.0
    etag = r.headers["ETag"]
    r304 = get_cells(app_client, auth, user_token, etag=etag)
    assert r304.status_code == 304 and r304.headers["ETag"] == etag
    # a new survey makes the document stale: rebuilt, a new version and ETag
    assert post_survey(survey_body(4)).status_code == 201
    built(app)
    r2 = get_cells(app_client, auth, user_token, etag=etag)
    assert r2.status_code == 200 and r2.headers["ETag"] != etag
    assert r2.json()["version"] == doc["version"] + 1 and r2.json()["surveys"] == 4
    assert_same(CellFingerprints.from_wire(r2.json()), in_process(tiny_building, (1, 2, 3, 4)))
    emission = EmissionParams.from_wire(r2.json()["emission"])
    assert emission == in_process_emission(tiny_building, (1, 2, 3, 4)) and emission.walks == 4


def test_one_walk_serves_the_default_emission(imported, post_survey, app, app_client, auth,
                                              user_token):  # fmt: skip
    assert post_survey(survey_body(1)).status_code == 201
    built(app)
    doc = get_cells(app_client, auth, user_token).json()
    assert doc["emission"] == {**EmissionParams().to_wire(), "fitted": "too_few_walks", "walks": 1}


def test_survey_is_idempotent(imported, post_survey, app_client, auth, user_token, make_token):
    body = survey_body(1)
    first = post_survey(body)
    again = post_survey(body)
    assert first.status_code == again.status_code == 201
    assert again.headers["Idempotent-Replayed"] == "true"
    assert again.json()["floor_surveys"] == 1 and again.json()["placed_scans"] == 12
    other = survey_body(1, sid=uuid.UUID(body["id"]))
    other["waypoints"][1]["x"] = 10.0
    r = post_survey(other)
    assert r.status_code == 409 and r.json()["field"] == "body.id"
    r = post_survey(body, token=make_token())
    assert r.status_code == 409 and r.json()["field"] == "body.id"
    # the same scans (by id) in a second survey: taken
    r = post_survey(survey_body(1))
    assert r.status_code == 409 and r.json()["field"] == "body.scans.0.id"
    got = app_client.get(f"/v1/surveys/{body['id']}", headers=auth(user_token))
    assert got.status_code == 200 and got.json()["scan_count"] == 12


def _bad(body: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    node: Any = body
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node[k]
    last = keys[-1]
    if value is _DROP:
        del node[last]
    else:
        node[int(last) if last.isdigit() else last] = value
    return body


_DROP = object()


@pytest.mark.parametrize(
    ("path", "value", "status", "field"),
    [
        ("waypoints.1.time", iso(T0), 422, "body.waypoints.1.time"),  # not increasing
        ("waypoints.1.x", 500.0, 422, "body.waypoints.1.x"),  # outside the floor
        ("waypoints.0.y", "NaN", 422, "body.waypoints.0.y"),
        ("waypoints", [], 422, "body.waypoints"),
        ("scans.0.readings.0.rssi", 5.0, 422, "body.scans.0.readings.0.rssi"),
        ("scans.0.readings.0.age", -1.0, 422, "body.scans.0.readings.0.age"),
        ("scans.0.timestamp", "2025-01-05T09:00:00Z", 422, "body.waypoints"),  # too long
        ("scans.3.timestamp", "2999-01-05T09:00:00Z", 422, "body.scans.3.timestamp"),  # future
        ("waypoints.1.time", "2999-01-05T09:00:00Z", 422, "body.waypoints.1.time"),
        ("waypoints.0.time", "1970-01-01T00:00:01Z", 422, "body.waypoints.0.time"),  # reset
        ("floor", "9", 404, "body.floor"),
        ("building", "nope", 404, "body.building"),
        ("device", _DROP, 422, "body.device"),
    ],
)
def test_bad_survey_names_the_field(imported, post_survey, path, value, status, field):
    body = survey_body(1)
    if value == iso(T0):
        value = iso(T0 + timedelta(minutes=1))  # = waypoint 0's time
    r = post_survey(_bad(body, path, value))
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["field"] == field


def test_unknown_cells_scope_names_the_query_parameter(imported, app_client, auth, user_token):
    r = get_cells(app_client, auth, user_token, building="nope")
    assert r.status_code == 404 and r.json()["field"] == "query.building"
    r = get_cells(app_client, auth, user_token, floor="nope")
    assert r.status_code == 404 and r.json()["field"] == "query.floor"


def test_rejected_survey_stores_nothing(imported, post_survey, app_client, auth, user_token):
    body = _bad(survey_body(1), "waypoints.1.x", 500.0)
    assert post_survey(body).status_code == 422
    fixed = survey_body(1)
    r = post_survey(fixed)  # its scan ids were not stored by the failed request
    assert r.status_code == 201 and r.json()["floor_surveys"] == 1


def test_room_binds_unchanged_by_surveys(
    imported, post_survey, post_bind, make_bind, app_client, auth, user_token
):
    assert post_bind(make_bind("1-A")).status_code == 201
    before = app_client.get(
        "/v1/fingerprints", params={"building": "tiny"}, headers=auth(user_token)
    )
    assert post_survey(survey_body(1)).status_code == 201
    after = app_client.get(
        "/v1/fingerprints", params={"building": "tiny"}, headers=auth(user_token)
    )
    assert before.json() == after.json() and before.headers["ETag"] == after.headers["ETag"]
    # a bind without inline scans takes the device's free uploads, never a survey's
    t0 = T0 + timedelta(minutes=1)
    body = make_bind("1-B", start=t0, seconds=11, scans=None, client_id="surveyor")
    r = post_bind(body)
    assert r.status_code == 409 and r.json()["field"] == "body.start"


def test_new_plan_rebuilds_the_cells(
    imported, post_survey, app, app_client, auth, user_token, admin_token, tiny_building
):
    from tests.server.conftest import import_plan

    assert post_survey(survey_body(1)).status_code == 201
    built(app)
    first = get_cells(app_client, auth, user_token)
    assert first.status_code == 200 and first.json()["plan_version"] == 1
    assert import_plan(app_client, auth(admin_token), "tiny", tiny_building).status_code == 200
    built(app)
    again = get_cells(app_client, auth, user_token, etag=first.headers["ETag"])
    assert again.status_code == 200 and again.json()["plan_version"] == 2
    assert again.json()["version"] == first.json()["version"] + 1
    assert again.json()["surveys"] == 1  # the survey survives the re-import


def test_survey_off_the_servers_clock_stores_nothing(imported, post_survey, app):
    from sqlalchemy import func, select

    from server.models import ScanRow

    body = _bad(survey_body(1), "scans.5.timestamp", "2999-01-05T09:00:00Z")
    r = post_survey(body)
    assert r.status_code == 422 and r.json()["type"] == "urn:oil:problem:time-in-future"
    with app.state.sessionmaker() as s:
        assert s.scalar(select(func.count()).select_from(ScanRow)) == 0
    assert post_survey(survey_body(1)).status_code == 201  # its ids are free
