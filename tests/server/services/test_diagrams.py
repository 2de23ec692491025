"""The floors' Voronoi diagrams held by the pipeline between binds: what is stored after
every bind equals a full recompute, also when another process (another app, hence another
memo) changed the floor in between, and a rolled-back bind leaves the memo as it was."""

from __future__ import annotations

import uuid

import numpy as np
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, example, given
from hypothesis import settings as hypothesis_settings
from hypothesis import strategies as st
from sqlalchemy import select

from oil.organic.voronoi import VoronoiFloor
from server.models import BuildingRow, FloorRow, OrganicFloorStateRow, SpaceRow
from server.organic.diagrams import DiagramMemo, update_floor
from server.services import coverage as cov
from server.services.coverage import read_cells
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


# ------------------------------------------------------ incremental path == full recompute

XY = st.lists(
    st.tuples(st.integers(0, 20), st.integers(0, 20)), min_size=1, max_size=20, unique=True
)
#: (bind: True / unbind: False, space index, another process wrote the floor first)
OPS = st.lists(st.tuples(st.booleans(), st.integers(0, 19), st.booleans()), max_size=25)
# Removing a centre site whose cell touches four others: each of its members goes to its
# own nearest corner (s05 -> s00, s06 -> s01, s07 -> s02, s08 -> s03).
CENTRE = [(0, 0), (10, 0), (0, 10), (10, 10), (5, 5), (4, 4), (6, 4), (4, 6), (6, 6)]
CENTRE_OPS = [(True, i, False) for i in range(5)] + [(False, 4, False)]
# The removed site s01 (10, 0) splits between the remaining site nearest it, s00 at 10 m
# (gets s04 (6, 2): 6.3 m from s00, 17.5 m from s02), and s02 at 19 m (gets s03 (10, 8):
# 11 m from s02, 12.8 m from s00).
SPLIT = [(0, 0), (10, 0), (10, 19), (10, 8), (6, 2)]
SPLIT_OPS = [(True, 0, False), (True, 2, False), (True, 1, False), (False, 1, False)]
# Ties: s02 at (1, 0) is as near s00 as s01 and goes to s00 (the name sorting first).
TIE = [(0, 0), (2, 0), (1, 0), (1, 5)]
TIE_OPS = [
    (True, 1, False),
    (True, 0, False),
    (False, 0, False),
    (True, 0, True),
    (False, 1, False),
]


def _floor(session, xy) -> int:
    b = BuildingRow(name=f"vor-{uuid.uuid4().hex[:8]}", plan_version=0)
    session.add(b)
    session.flush()
    fl = FloorRow(building_id=b.id, name="0", level=0)
    session.add(fl)
    session.flush()
    for k, (x, y) in enumerate(xy):
        session.add(
            SpaceRow(
                building_id=b.id,
                floor_id=fl.id,
                name=f"s{k:02d}",
                type_code="room",
                category="room",
                centroid_x=float(x),
                centroid_y=float(y),
            )
        )
    session.flush()
    cov.recompute_floor(session, floor=fl, bound=[])  # as an import leaves it
    return fl.id


@hypothesis_settings(
    max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(xy=XY, ops=OPS)
@example(xy=CENTRE, ops=CENTRE_OPS)
@example(xy=SPLIT, ops=SPLIT_OPS)
@example(xy=TIE, ops=TIE_OPS)
def test_incremental_diagram_equals_full_recompute(engine, xy, ops):
    """The bind pipeline's path (:func:`server.organic.diagrams.update_floor`): the floor's
    diagram held in the memo between committed binds and updated in place with
    ``add_site``/``remove_site``; rebuilt from the stored state only when another process
    wrote the floor in between. After every bind the stored state and the held diagram equal
    a full recompute from the bound set."""
    from server.db import make_sessionmaker

    maker = make_sessionmaker(engine)
    with maker() as s, s.begin():
        fid = _floor(s, xy)
    names = tuple(f"s{k:02d}" for k in range(len(xy)))
    centroids = np.array(xy, dtype=float)
    memo, bound, held = DiagramMemo(), set(), None
    for bind, i, other_process in ops:
        name = names[i % len(names)]
        if (name in bound) == bind:
            continue  # the pipeline calls update_floor only when a space's bound state flips
        if other_process:
            memo = DiagramMemo()  # another app's memo: this one's is stale
        with maker() as s, s.begin():
            floor = s.get(FloorRow, fid)
            new = update_floor(
                s,
                memo=memo,
                floor=floor,
                spaces=cov.floor_spaces(s, floor_id=fid),
                plan_version=0,
                became_bound=[name] if bind else [],
                became_unbound=[] if bind else [name],
            )
        assert new is not None  # the bound set changed, so the diagram did
        if held is not None and not other_process:
            assert new.diagram is held  # updated in place, not rebuilt
        memo.put(new)  # committed
        held = new.diagram
        (bound.add if bind else bound.discard)(name)
        full = VoronoiFloor.from_bound(centroids, names, sorted(bound))
        with maker() as s:
            st_ = s.get(OrganicFloorStateRow, fid)
            assert read_cells(s, floor_id=fid) == full.to_state()
            assert st_.coverage_version == new.version
        assert held.to_state() == full.to_state()
        np.testing.assert_array_equal(held.dist2, full.dist2)
        assert sorted(held.members) == sorted(full.members)
        for site, members in full.members.items():
            np.testing.assert_array_equal(held.members[site], members)
            assert held.reach2[site] == full.reach2[site]  # farthest member, squared
        # each space in the cell of its nearest bound space, ties to the name sorting first
        for k, n in enumerate(names):
            if bound:
                d = {
                    b: float(np.sum((centroids[names.index(b)] - centroids[k]) ** 2)) for b in bound
                }
                assert full.to_state()["site"][n] == min(sorted(bound), key=lambda b: d[b])
    if held is not None:
        for c in cov.cells(held):
            assert c["n"] == len(c["unbound"]) and not set(c["unbound"]) & bound


def test_hard_cases_by_hand():
    """The three @example cases above, their answers worked out by hand."""
    vf = VoronoiFloor(np.array(CENTRE, dtype=float), [f"s{k:02d}" for k in range(9)])
    for k in range(5):
        vf.add_site(k)
    assert [vf.site_of(k) for k in range(5, 9)] == [4, 4, 4, 4]
    vf.remove_site(4)
    assert [vf.site_of(k) for k in range(4, 9)] == [0, 0, 1, 2, 3]  # s04 at (5,5): tie -> s00
    vf = VoronoiFloor(np.array(SPLIT, dtype=float))
    for k in (0, 2, 1):
        vf.add_site(k)
    assert [vf.site_of(k) for k in (3, 4)] == [1, 1]
    vf.remove_site(1)
    assert [vf.site_of(k) for k in (1, 3, 4)] == [0, 2, 0]
    vf = VoronoiFloor(np.array(TIE, dtype=float))
    vf.add_site(1)
    vf.add_site(0)
    assert [vf.site_of(k) for k in range(4)] == [0, 1, 0, 0]  # (1,5): 5.10 m to both
    vf.remove_site(0)
    assert [vf.site_of(k) for k in range(4)] == [1, 1, 1, 1]
