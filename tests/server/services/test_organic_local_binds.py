"""The density-adaptive neighbourhood in the server's filter (issue 5): neighbours reach the
filter nearest first on both input paths (cache and SQL), and with ``local_binds=K`` the
server decides as the science filter ``BindFilter(local_binds=K)`` does on the same binds."""

from __future__ import annotations

from datetime import timedelta

import numpy as np
import pytest
from sqlalchemy import select

from oil.organic.bind_filter import BindFilter, Binds
from oil.organic.bind_store import building_neighbours
from oil.organic.signal_distance import UNHEARD_DBM
from server.models import BindFeatureRow, BindRow, BuildingRow, SpaceRow
from server.organic.config import OrganicConfig
from server.organic.inputs import CacheInputs
from server.organic.statuses import StatusWrites
from server.settings import OrganicSettings
from tests.server.conftest import T0, bind_payload, examine, import_plan, use_config

GOOD = {1: -50.0, 2: -60.0, 3: -70.0}
FAR = {7: -40.0, 8: -50.0, 9: -60.0}  # another area's APs altogether


def body(space: str, aps: dict[int, float], k: int) -> dict:
    return bind_payload(
        space,
        start=T0 + timedelta(minutes=k),
        seconds=30,
        client_id=f"phone-{k}",
        readings=[{f"aa:bb:cc:00:02:{a:02x}": v - i for a, v in aps.items()} for i in range(2)],
    )


def _use(app, **kw) -> OrganicConfig:
    return use_config(app, method="contrast", **kw).config


def _spaces(s) -> tuple[BuildingRow, dict[str, SpaceRow]]:
    b = s.scalar(select(BuildingRow).where(BuildingRow.name == "tiny"))
    rows = s.scalars(select(SpaceRow).where(SpaceRow.building_id == b.id))
    return b, {sp.name: sp for sp in rows}


def _from_env() -> OrganicConfig:
    return OrganicConfig.from_settings(OrganicSettings())


def test_env_local_binds(monkeypatch):
    monkeypatch.setenv("OIL_FILTER_LOCAL_BINDS", "24")
    cfg = _from_env()
    assert cfg.local_binds == 24 and cfg.bind_filter().local_binds == 24
    for off in ("0", "none"):
        monkeypatch.setenv("OIL_FILTER_LOCAL_BINDS", off)
        assert _from_env().bind_filter().local_binds is None
    monkeypatch.setenv("OIL_FILTER_LOCAL_BINDS", "-3")
    with pytest.raises(ValueError, match="OIL_FILTER_LOCAL_BINDS"):
        _from_env()
    monkeypatch.delenv("OIL_FILTER_LOCAL_BINDS")
    assert _from_env().local_binds == OrganicConfig.local_binds == 24


def test_documented_filter_defaults(monkeypatch):
    """The documented defaults as literals: K = 24, window 50, support 0.025, margin 3 dB."""
    for var in (
        "LOCAL_BINDS",
        "MAX_SPACE_BINDS",
        "SUPPORT_FRACTION",
        "MARGIN",
        "METHOD",
        "NEIGHBOUR_SUPPORT",
        "NEIGHBOUR_MIN_BINDS",
        "NEIGHBOUR_OUTLIER",
    ):
        monkeypatch.delenv(f"OIL_FILTER_{var}", raising=False)
    for cfg in (OrganicConfig(), _from_env()):
        assert (cfg.local_binds, cfg.max_space_binds) == (24, 50)
        assert (cfg.support_fraction, cfg.margin, cfg.method) == (0.025, 3.0, "contrast")
        f = cfg.bind_filter()
        assert (f.local_binds, f.support_fraction, f.margin) == (24, 0.025, 3.0)
        assert (f.neighbour_support, f.neighbour_min_binds, f.neighbour_outlier) == (0.2, 20, 3.0)


def test_env_neighbour_outlier(monkeypatch):
    monkeypatch.setenv("OIL_FILTER_NEIGHBOUR_OUTLIER", "5")
    assert _from_env().bind_filter().neighbour_outlier == 5.0
    for off in ("none", "off"):
        monkeypatch.setenv("OIL_FILTER_NEIGHBOUR_OUTLIER", off)
        assert _from_env().bind_filter().neighbour_outlier is None
    monkeypatch.setenv("OIL_FILTER_NEIGHBOUR_OUTLIER", "-1")
    with pytest.raises(ValueError, match="neighbour_outlier"):
        _from_env()


def test_env_neighbour_support(monkeypatch):
    monkeypatch.setenv("OIL_FILTER_NEIGHBOUR_SUPPORT", "0.3")
    assert _from_env().bind_filter().neighbour_support == 0.3
    for off in ("none", "off"):
        monkeypatch.setenv("OIL_FILTER_NEIGHBOUR_SUPPORT", off)
        assert _from_env().bind_filter().neighbour_support is None
    monkeypatch.setenv("OIL_FILTER_NEIGHBOUR_SUPPORT", "0")
    assert _from_env().neighbour_support == 0.0  # the nearest match, not off
    monkeypatch.setenv("OIL_FILTER_NEIGHBOUR_SUPPORT", "1.5")
    with pytest.raises(ValueError, match="OIL_FILTER_NEIGHBOUR_SUPPORT"):
        _from_env()


def test_neighbours_reach_the_filter_nearest_first_on_both_paths(
    imported, app, post_bind, tiny_building, monkeypatch
):
    """Binds arrive farthest neighbour last (SQL's most-recent-first row order is then far
    to near); both paths hand the filter 1-A's neighbours as neighbour_graph orders them."""
    cfg = _use(app)
    pipeline = app.state.pipeline
    for k, sp in enumerate(["1-B", "1-B", "1-CORR", "1-C", "1-C", "1-A"]):
        assert post_bind(body(sp, GOOD, k)).status_code == 201
    graph = building_neighbours(tiny_building, radius=cfg.radius)
    with app.state.sessionmaker() as s:
        b, by_name = _spaces(s)
        name_of = {sp.id: n for n, sp in by_name.items()}
        with_binds = set(s.scalars(select(BindRow.space_id).where(BindRow.status == "accepted")))
        checked = 0
        for name, sp in by_name.items():
            nbr_ids = pipeline.neighbours(s, sp)
            assert [name_of[i] for i in nbr_ids] == list(graph[name]), name
            own = pipeline.sql.own_binds(s, sp.id, cfg.max_space_binds, None)
            groups = {"space": sp, "own": own, "nbr_ids": nbr_ids, "config": cfg}
            _, sql, _ = pipeline.sql.groups(s, **groups, writes=StatusWrites())
            with pipeline.caches.validated(s, b) as cache:
                _, cached, _ = CacheInputs(cache).groups(s, **groups, writes=StatusWrites())
            want = [n for n in graph[name] if by_name[n].id in with_binds]
            assert [name_of[int(k)] for k in sql] == want, name
            assert [name_of[int(k)] for k in cached] == want, name
            checked += len(want) > 1
        s.rollback()
    assert checked >= 3  # orders of several neighbours were compared


def _science_inputs(s, by_name, space: str, graph, per_space: int):
    """The same binds as the science filter takes them: the space's binds, its neighbours'
    accepted binds (neighbour_graph order, most recent first), the building's other
    accepted binds as the context; one matrix over all their APs (-100 dBm unheard)."""
    rows = s.execute(
        select(BindRow.id, BindRow.space_id, BindRow.status, BindFeatureRow.mean)
        .join(BindFeatureRow, BindFeatureRow.bind_id == BindRow.id)
        .order_by(BindRow.id.desc())
    ).all()
    aps = sorted({a for *_, m in rows for a in m})
    col = {a: j for j, a in enumerate(aps)}

    def binds(sel) -> Binds:
        v = np.full((len(sel), len(aps)), UNHEARD_DBM)
        for i, (*_, m) in enumerate(sel):
            for a, x in m.items():
                v[i, col[a]] = x
        return Binds(tuple(r[0] for r in sel), v)

    sid = by_name[space].id
    own = sorted((r for r in rows if r[1] == sid), key=lambda r: r[0])
    acc = [r for r in rows if r[2] == "accepted" and r[1] != sid]
    nbrs = {n: binds([r for r in acc if r[1] == by_name[n].id][:per_space]) for n in graph[space]}
    return binds(own), nbrs, binds(acc)


@pytest.mark.parametrize("k", [None, 2])
def test_server_decides_as_the_science_filter_with_local_binds(
    imported, app, post_bind, tiny_building, monkeypatch, k
):
    """Planted: 1-B (4 m from 1-A) hears GOOD, 1-C (8 m) hears FAR, and 1-C's binds are the
    most recent. A FAR bind named 1-A has 1-C in its neighbourhood with every neighbour
    (accepted), but with K = 2 the local binds stop at 1-B — the nearest — and it is
    rejected (FAR matches 1-C's binds in the context far better). The server's stored
    statuses and its decisions from the cache and from SQL equal the science filter's."""
    cfg = _use(app, local_binds=k)
    pipeline = app.state.pipeline
    stream = [("1-B", GOOD), ("1-B", GOOD), ("1-C", FAR), ("1-C", FAR), ("1-A", GOOD)]
    for i, (sp, aps) in enumerate(stream):
        assert post_bind(body(sp, aps, i)).json()["status"] == "accepted", (i, sp)
    planted = post_bind(body("1-A", FAR, len(stream))).json()
    assert planted["status"] == ("accepted" if k is None else "rejected")

    graph = building_neighbours(tiny_building, radius=cfg.radius)
    with app.state.sessionmaker() as s:
        b, by_name = _spaces(s)
        own, nbrs, context = _science_inputs(s, by_name, "1-A", graph, cfg.max_neighbour_binds)
        want = BindFilter(method="contrast", margin=cfg.margin, local_binds=k).examine(
            "1-A", own, nbrs, context
        )
        want_st = dict(zip(own.ids, want.accepted.tolist(), strict=True))
        stored = dict(
            s.execute(
                select(BindRow.id, BindRow.status).where(BindRow.space_id == by_name["1-A"].id)
            ).all()
        )
        assert {i: st == "accepted" for i, st in stored.items()} == want_st
        with pipeline.caches.validated(s, b) as cache:
            cached = examine(s, pipeline, by_name["1-A"], cache=cache)
        s.rollback()
        sql = examine(s, pipeline, by_name["1-A"])
        s.rollback()
    for got in (cached.decision, sql.decision):
        assert dict(zip(got.ids, got.accepted.tolist(), strict=True)) == want_st
        by_id = dict(zip(got.ids, got.scores.tolist(), strict=True))
        np.testing.assert_allclose([by_id[i] for i in own.ids], want.scores, atol=1e-9)


def test_neighbours_at_equal_distance_are_ordered_by_name(app_client, admin_token, auth, app):
    """Ties by name, as neighbour_graph (not by id): "1-Z" is imported first (lower id)."""
    from shapely.geometry import Polygon

    from oil.floorplan.model import Building, Floor, Space, SpaceCategory

    def room(name: str, x: float) -> Space:
        poly = Polygon([(x, 0), (x + 4, 0), (x + 4, 4), (x, 4)])
        c = poly.centroid
        return Space(name, "OFF", SpaceCategory.ROOM, centroid=(c.x, c.y), polygon=poly)

    spaces = (room("1-Z", 0), room("1-M", 4), room("1-A", 8))
    plan = Building(name="ties", floors=(Floor(name="1", level=1, elevation=0.0, spaces=spaces),))
    r = import_plan(app_client, auth(admin_token), "ties", plan)
    assert r.status_code == 200, r.text
    with app.state.sessionmaker() as s:
        rows = s.scalars(select(SpaceRow).join(BuildingRow).where(BuildingRow.name == "ties"))
        by_name = {sp.name: sp for sp in rows}
        assert by_name["1-Z"].id < by_name["1-A"].id
        name_of = {sp.id: n for n, sp in by_name.items()}
        got = app.state.pipeline.plan.neighbours(
            s, building_id=by_name["1-M"].building_id, space_id=by_name["1-M"].id, radius=20.0
        )
        assert [name_of[i] for i in got] == ["1-A", "1-Z"]
