"""The bind filter in busy, adjacent rooms (issue 16), through the app on both back ends:
the in-process, smaller version of ``bench/bench_busy_rooms.py`` (8 users x 20 binds to 4
neighbouring rooms, 10 % naming another of them)."""

from __future__ import annotations

from datetime import timedelta

import numpy as np
from sqlalchemy import select

from client import OilClient, Reading, Scan
from oil.floorplan.geojson import dump_geojson
from oil.sim.bind_stream import adjacent_rooms, busy_adjacent_stream, rejection_scores
from oil.sim.building import generate_office_building
from server.models import BindRow
from tests.server.conftest import use_config


def _run(app, app_client, admin_token, make_token) -> tuple[int, float, float]:
    plan = generate_office_building(seed=0)
    stream = busy_adjacent_stream(plan, users=8, binds_per_user=20)
    kw = {"base_url": "http://testserver", "transport": app_client._transport}
    with OilClient(token=admin_token, **kw) as admin:
        admin.import_floorplan("bench", dump_geojson(plan), format="geojson")
    clients = [
        OilClient(token=make_token(), device_id=f"dev-{i}", device_model="bench", **kw)
        for i in range(8)
    ]
    ids = []
    for b in stream:
        scans = [
            Scan(b.start + timedelta(seconds=j), tuple(Reading(m, v) for m, v in sc))
            for j, sc in enumerate(b.scans)
        ]
        end = b.start + timedelta(seconds=b.seconds)
        ids.append(clients[b.user].submit_bind(b.claimed, b.start, end, scans=scans).id)
    with app.state.sessionmaker() as s:
        status = dict(s.execute(select(BindRow.client_uuid, BindRow.status)).all())
    wrong = np.array([b.wrong for b in stream])
    rejected = np.array([status[i] == "rejected" for i in ids])
    return int(wrong.sum()), *rejection_scores(wrong, rejected)


def test_busy_adjacent_rooms_recall_at_precision(app, app_client, admin_token, make_token):
    """Default filter (contrast + the per-neighbour support ratio): every wrong bind of the
    small stream rejected, no good one (bench at 8 x 200: 1.00 / 1.00; the pooled contrast
    alone, OIL_FILTER_NEIGHBOUR_SUPPORT=none, 1.00 / 0.47-0.48)."""
    n_wrong, precision, recall = _run(app, app_client, admin_token, make_token)
    assert n_wrong >= 8
    assert precision >= 0.95 and recall >= 0.85


def test_busy_adjacent_rooms_pooled_contrast_alone_misses_them(
    app, app_client, admin_token, make_token
):
    """Without the ratio the wrong binds from one adjacent room vouch for each other."""
    use_config(app, neighbour_support=None)
    _, precision, recall = _run(app, app_client, admin_token, make_token)
    assert precision >= 0.95 and recall < 0.85


def test_the_rooms_are_neighbours():
    plan = generate_office_building(seed=0)
    names = adjacent_rooms(plan, 4)
    c = np.array([s.centroid for s in plan.floors[0].spaces if s.name in names])
    assert len(set(names)) == 4
    assert np.linalg.norm(c[:, None] - c[None], axis=-1).max() < 20.0  # the filter radius
