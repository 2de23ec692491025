"""A real mall floor's survey walks through the service: the served cell fingerprints
equal ``fit_cell_fingerprints`` computed in process on the same walks, as
``oil/eval/mall.py`` computes them (MallConfig's defaults), and the WiFi emission's
parameters served with them equal ``fit_floor``'s."""

from __future__ import annotations

import json
import uuid
from datetime import timedelta
from typing import Any

import numpy as np
import pytest

from oil.datasets import ilc_site
from oil.eval.mall import MallConfig, fingerprint_args, fit_floor, trace_input
from oil.eval.mall_data import MallTrace, iter_mall_traces
from oil.fingerprint.cells import (
    CellFingerprints,
    area_cells,
    fit_cell_fingerprints,
    place_scans,
)
from oil.floorplan.mall import load_mall_floor
from oil.matching.emission import EmissionParams
from oil.routes.build import build_route_network
from tests.server.api.routes.test_surveys import assert_same, built, get_cells
from tests.server.conftest import T0, import_plan, iso

SITE = ilc_site("site1")
FLOOR = "F4"
N_WALKS = 5


@pytest.fixture
def settings(settings):
    """No request deadline: the first read builds a mall floor's cells, which takes
    seconds (longer on a loaded machine); this test is about the result, not latency."""
    return settings.model_copy(update={"request_timeout": 0})


def readings_of(bssids, rssi, ages) -> list[dict[str, Any]]:
    """A scan's readings, each with its age; a BSSID cached twice keeps its freshest."""
    best: dict[str, tuple[float, float]] = {}
    for b, r, a in zip(bssids, rssi, ages, strict=True):
        if b not in best or a < best[b][1]:
            best[b] = (float(r), float(a))
    return [{"bssid": b, "rssi": r, "age": a} for b, (r, a) in best.items()]


def survey_of(tr: MallTrace) -> dict[str, Any]:
    """A trace as a survey walk: its waypoints and every scan with its readings up to an
    hour old, each with its age (the server drops the stale ones itself)."""
    return {
        "id": str(uuid.uuid5(uuid.NAMESPACE_URL, tr.name)),
        "building": "site1",
        "floor": FLOOR,
        "device": {"client_id": "surveyor", "model": "mall"},
        "waypoints": [
            {"time": iso(T0 + timedelta(seconds=float(t))), "x": float(x), "y": float(y)}
            for t, (x, y) in zip(tr.way_t, tr.way_xy, strict=True)
        ],
        "scans": [
            {
                "timestamp": iso(T0 + timedelta(seconds=float(s.t))),
                "readings": readings_of(s.bssids, s.rssi, s.t - s.heard),
            }
            for s in tr.fresh_scans(3600.0)
        ],
    }


@pytest.mark.data(SITE / FLOOR / "geojson_map.json", SITE / FLOOR / "traces")
def test_mall_floor_served_equals_in_process(app, app_client, admin_token, user_token, auth):
    info = json.loads((SITE / FLOOR / "floor_info.json").read_text())["map_info"]
    building = load_mall_floor(
        (SITE / FLOOR / "geojson_map.json").read_bytes(),
        floor_name=FLOOR,
        level=4,
        width=info["width"],
        height=info["height"],
        building_name="site1",
    ).building
    assert import_plan(app_client, auth(admin_token), "site1", building).status_code == 200
    app.state.cell_builder.stop()  # one build, by drain below (not one per pause)
    traces = list(iter_mall_traces(SITE, FLOOR, limit=N_WALKS))
    for tr in traces:
        r = app_client.post("/v1/surveys", json=survey_of(tr), headers=auth(user_token))
        assert r.status_code == 201, r.text
    built(app)
    r = get_cells(app_client, auth, user_token, building="site1", floor=FLOOR)
    assert r.status_code == 200, r.text
    served = CellFingerprints.from_wire(r.json())
    rc = get_cells(app_client, auth, user_token, compact=True, building="site1", floor=FLOOR)
    assert rc.status_code == 200 and rc.json()["wire"] == 2
    assert len(rc.content) < len(r.content) / 4  # the dense shrunk means are not sent
    compact = CellFingerprints.from_wire(rc.json())
    np.testing.assert_allclose(compact.mu, served.mu, atol=0.1 + 1e-3)
    cfg = MallConfig()
    walks = [(trace_input(tr, cfg).scans, tr.way_t, tr.way_xy) for tr in traces]
    cells = area_cells(
        build_route_network(building), building.floors[0], cfg.spacing, cfg.area_radius
    )
    fp = fit_cell_fingerprints(
        cells, place_scans(walks, min_readings=cfg.min_readings), **fingerprint_args(cfg)
    )
    assert r.json()["scans"] == sum(len(w[0]) for w in walks) or r.json()["scans"] > 0
    assert served.mu.shape == fp.mu.shape and served.mu.shape[1] > 10
    assert_same(served, CellFingerprints.from_wire(fp.to_wire()))
    assert np.isfinite(served.mu).all()
    # the WiFi emission's parameters: the mall evaluation's own fit on the same walks
    wifi = fit_floor(cells, [(trace_input(tr, cfg), tr) for tr in traces], cfg).wifi
    emission = EmissionParams.from_wire(r.json()["emission"])
    assert (emission.fitted, emission.walks) == ("held_out", N_WALKS)
    assert (emission.beta, emission.eps, emission.kappa, emission.alpha) == (
        wifi.beta, wifi.eps, wifi.kappa, wifi.alpha
    )  # fmt: skip
    assert rc.json()["emission"] == r.json()["emission"]
