"""GET /v1/buildings/{b}/calibration: per-model Eq. 4.4 onto the fingerprint scale, learned
from accepted binds where models share spaces; ETag/304, lazy recompute, 404."""

from __future__ import annotations

import uuid

import pytest

from server.models import BuildingRow
from server.services.calibration import (
    CalibrationCache,
    building_version,
    compute_calibration,
)
from tests.server.conftest import bind_payload

SPACES = ("1-A", "1-B", "1-C")
N_AP = 8  # 3 spaces x 8 APs = 24 co-located pairs (>= MIN_PAIRS = 20)


def level(space: str, ap: int) -> float:
    """Model A's mean dBm of AP ``ap`` in ``space`` (spread over -90..-40)."""
    return -90.0 + ((SPACES.index(space) * 17 + ap * 7) % 50)


def bind_body(space: str, model: str, transform, *, aps=range(N_AP), n: int = 3) -> dict:
    return bind_payload(
        space,
        client_id=f"{model}-{uuid.uuid4().hex[:4]}",
        model=model,
        readings=[
            {f"aa:bb:cc:00:01:{a:02x}": round(transform(level(space, a)) + i - 1, 1) for a in aps}
            for i in range(n)
        ],
    )


def post_models(post_bind, transforms: dict) -> None:
    for space in SPACES:
        for model, tf in transforms.items():
            r = post_bind(bind_body(space, model, tf))
            assert r.status_code in (200, 201), r.text
            assert r.json()["status"] == "accepted", r.json()


def get_cal(app_client, auth, token, building="tiny", etag=None):
    headers = auth(token)
    if etag:
        headers["If-None-Match"] = etag
    return app_client.get(f"/v1/buildings/{building}/calibration", headers=headers)


def test_two_models_with_a_known_offset(imported, post_bind, app_client, auth, user_token):
    # Model B reads 5 dB stronger than A everywhere; both bound every space once.
    post_models(post_bind, {"A": lambda x: x, "B": lambda x: x + 5.0})
    r = get_cal(app_client, auth, user_token)
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["scale"] == "fingerprints" and doc["n_binds"] == 6 and not doc["slope"]
    a, b = doc["models"]["A"], doc["models"]["B"]
    assert a["calibrated"] and b["calibrated"]
    assert a["n_pairs"] == b["n_pairs"] == len(SPACES) * N_AP and a["n_binds"] == 3
    # The fingerprints pool both equally: each model is mapped onto their mix, A up by
    # half the offset and B down by half, so that A's x and B's x + 5 meet.
    assert a["beta"] == b["beta"] == 1.0
    assert a["alpha"] == pytest.approx(2.5, abs=1e-3)
    assert b["alpha"] == pytest.approx(-2.5, abs=1e-3)
    assert a["alpha"] - b["alpha"] == pytest.approx(5.0, abs=1e-3)


def test_etag_304_and_lazy_recompute(app, imported, post_bind, app_client, auth, user_token):
    app.state.calibration_cache = CalibrationCache(min_interval=0)  # always current
    post_models(post_bind, {"A": lambda x: x, "B": lambda x: x - 4.0})
    r = get_cal(app_client, auth, user_token)
    etag = r.headers["ETag"]
    assert r.headers["Cache-Control"] == "private, no-cache"
    again = get_cal(app_client, auth, user_token, etag=etag)
    assert again.status_code == 304 and again.headers["ETag"] == etag and not again.content
    # A third model binds: the version moves, the old ETag no longer matches, and the
    # document is recomputed with it (too little overlap: one space, 8 pairs -> identity).
    assert post_bind(bind_body("1-A", "C", lambda x: x + 9.0)).json()["status"] == "accepted"
    r2 = get_cal(app_client, auth, user_token, etag=etag)
    assert r2.status_code == 200 and r2.headers["ETag"] != etag
    c = r2.json()["models"]["C"]
    assert c == {
        "beta": 1.0,
        "alpha": 0.0,
        "calibrated": False,
        "n_pairs": N_AP,
        "n_binds": 1,
        "residual_db": None,
    }
    assert r2.json()["version"] > r.json()["version"]


def test_no_binds_unknown_building_alone_and_unknown_models(
    app, imported, post_bind, app_client, auth, user_token
):
    app.state.calibration_cache = CalibrationCache(min_interval=0)
    r = get_cal(app_client, auth, user_token)
    assert r.status_code == 200 and r.json()["models"] == {} and r.json()["n_binds"] == 0
    r = get_cal(app_client, auth, user_token, building="nowhere")
    assert r.status_code == 404
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["field"] == "path.building"
    assert app_client.get("/v1/buildings/tiny/calibration").status_code == 401
    # A alone in its spaces but for one "unknown" bind: 8 pairs, identity; "unknown" pools
    # but gets no transform.
    for space in SPACES:
        post_bind(bind_body(space, "A", lambda x: x))
    post_bind(bind_body("1-A", "unknown", lambda x: x + 3.0))
    doc = get_cal(app_client, auth, user_token).json()
    assert set(doc["models"]) == {"A"} and doc["n_binds"] == 4
    assert doc["models"]["A"]["n_pairs"] == N_AP and not doc["models"]["A"]["calibrated"]


def test_a_recent_document_is_served_while_binds_arrive(
    app, imported, post_bind, app_client, auth, user_token
):
    now = [1000.0]
    app.state.calibration_cache = CalibrationCache(min_interval=30, clock=lambda: now[0])
    post_models(post_bind, {"A": lambda x: x, "B": lambda x: x + 2.0})
    first = get_cal(app_client, auth, user_token)
    post_bind(bind_body("1-A", "C", lambda x: x))
    now[0] += 10  # within the interval: the same document, ETag and version
    r = get_cal(app_client, auth, user_token)
    assert r.json() == first.json() and r.headers["ETag"] == first.headers["ETag"]
    assert get_cal(app_client, auth, user_token, etag=first.headers["ETag"]).status_code == 304
    now[0] += 25  # past it: recomputed at the current version, with C
    r = get_cal(app_client, auth, user_token, etag=first.headers["ETag"])
    assert r.status_code == 200 and "C" in r.json()["models"]
    assert r.json()["version"] > first.json()["version"]


def test_slope_fit_recovers_a_known_linear_transform(
    app, imported, post_bind, app_client, auth, user_token
):
    # B = 0.8 A - 10: fitted with slopes, the two served transforms compose to exactly that.
    post_models(post_bind, {"A": lambda x: x, "B": lambda x: 0.8 * x - 10.0})
    r = app_client.get(
        "/v1/buildings/tiny/calibration", params={"slope": "true"}, headers=auth(user_token)
    )
    doc = r.json()
    assert (
        doc["slope"] and r.headers["ETag"] != get_cal(app_client, auth, user_token).headers["ETag"]
    )
    a, bb = doc["models"]["A"], doc["models"]["B"]
    beta, alpha = a["beta"] / bb["beta"], (a["alpha"] - bb["alpha"]) / bb["beta"]
    assert beta == pytest.approx(0.8, abs=0.01) and alpha == pytest.approx(-10.0, abs=0.5)
    assert a["residual_db"] < 0.1
    with app.state.sessionmaker() as s:  # the service function gives the same
        b = s.query(BuildingRow).filter_by(name="tiny").one()
        same = compute_calibration(
            s, building=b, version=building_version(s, building=b), slope=True
        )
    assert same == doc


@pytest.mark.parametrize("db_backend", ["sqlite"], indirect=True)
def test_openapi_describes_the_endpoint(app_client):
    spec = app_client.get("/openapi.json").json()
    op = spec["paths"]["/v1/buildings/{building}/calibration"]["get"]
    assert "304" in op["responses"] and "404" in op["responses"]
    ref = op["responses"]["200"]["content"]["application/json"]["schema"]["$ref"]
    assert ref.endswith("/BuildingCalibration")
    assert "ModelCalibration" in spec["components"]["schemas"]
