"""The floors' Voronoi diagrams held by the pipeline between binds: what is stored after
every bind equals a full recompute, also when another process (another app, hence another
memo) changed the floor in between, and a rolled-back bind leaves the memo as it was."""

from __future__ import annotations

import uuid

from fastapi.testclient import TestClient
from sqlalchemy import select

from oil.organic.voronoi import VoronoiFloor
from server.models import FloorRow, OrganicFloorStateRow
from server.services import coverage as cov
from tests.conftest import bearer
from tests.server.conftest import WrappedPipeline, bind_payload

APS = {
    "1-A": {1: -50.0, 2: -60.0},
    "1-B": {3: -50.0, 4: -60.0},
    "1-C": {5: -50.0, 6: -60.0},
    "1-CORR": {7: -50.0, 8: -60.0},
}


def body(space: str) -> dict:
    aps = APS[space]
    return bind_payload(
        space,
        client_id=f"phone-{uuid.uuid4().hex[:4]}",
        readings=[{f"aa:bb:cc:00:03:{a:02x}": v - i for a, v in aps.items()} for i in range(2)],
    )


def stored_is_recomputed(app) -> int:
    """Floor 1's stored diagram equals a full recompute from its bound spaces; its
    coverage version."""
    with app.state.sessionmaker() as s:
        fl = s.scalar(select(FloorRow).where(FloorRow.name == "1"))
        st = s.get(OrganicFloorStateRow, fl.id)
        sp = cov.floor_spaces(s, floor_id=fl.id)
        want = VoronoiFloor.from_bound(sp.xy, sp.names, sorted(cov.bound_spaces(s, fl.id)))
        assert cov.read_cells(s, floor_id=fl.id) == want.to_state()
        return int(st.coverage_version)


def test_diagrams_follow_the_database_across_two_apps(imported, app, settings, user_token):
    from server.main import create_app

    other = create_app(settings)
    memo = app.state.pipeline.diagrams
    try:
        with TestClient(app) as c1, TestClient(other) as c2:
            versions = []
            for k, (c, sp) in enumerate(
                [(c1, "1-A"), (c1, "1-B"), (c2, "1-C"), (c1, "1-CORR"), (c1, "1-A")]
            ):
                assert (
                    c.post("/v1/binds", json=body(sp), headers=bearer(user_token)).status_code
                    == 201
                )
                versions.append(stored_is_recomputed(app))
                if k == 1:  # app 1 holds floor 1's diagram at the stored version
                    (held,) = memo._held.values()
                    assert held.version == versions[-1]
        assert versions == sorted(versions) and versions[-1] > versions[0]
        (held,) = memo._held.values()
        assert held.version == versions[-1]  # caught up after the other app's change
    finally:
        other.state.engine.dispose()


def test_a_rolled_back_bind_leaves_no_diagram_behind(imported, app, post_bind):
    assert post_bind(body("1-A")).status_code == 201
    pipeline = app.state.pipeline
    (before,) = pipeline.diagrams._held.values()

    def boom(session, bind):
        raise RuntimeError("after the pipeline")

    app.state.pipeline = WrappedPipeline(pipeline, after=boom)
    assert post_bind(body("1-B")).status_code == 500
    assert pipeline.diagrams._held == {}  # handed out, never given back
    app.state.pipeline = pipeline
    assert post_bind(body("1-B")).status_code == 201
    (after,) = pipeline.diagrams._held.values()
    assert after.version == before.version + 1 == stored_is_recomputed(app)
