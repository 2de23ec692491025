"""The accepted-bind cache of the bind pipeline (server/organic/cache.py): its view is
the database's accepted binds after every bind, also when another process (another
engine, hence another cache) stored binds in between, and the filter decides the same
from it as from SQL."""

from __future__ import annotations

import uuid
from collections import defaultdict
from datetime import timedelta

import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from server.models import BindFeatureRow, BindRow, BuildingRow, SpaceRow
from server.organic.statuses import StatusChange, StatusWrites, store_statuses
from tests.conftest import bearer
from tests.server.conftest import T0, WrappedPipeline, bind_payload, examine, import_plan

SPACES = ["1-A", "1-B", "1-C", "1-CORR", "2-HALL"]


def _signature(rng: np.random.Generator) -> dict[int, float]:
    aps = rng.choice(12, size=5, replace=False)
    return {int(a): float(rng.uniform(-85, -45)) for a in aps}


def _stream(n: int, seed: int = 0) -> list[dict]:
    """``n`` bind bodies over the tiny building, 20 % naming a wrong space."""
    rng = np.random.default_rng(seed)
    sig = {sp: _signature(rng) for sp in SPACES}
    out = []
    for k in range(n):
        true = SPACES[int(rng.integers(len(SPACES)))]
        claim = SPACES[int(rng.integers(len(SPACES)))] if rng.random() < 0.2 else true
        t = T0 + timedelta(minutes=k)
        out.append(
            bind_payload(
                claim,
                start=t,
                seconds=30,
                client_id=f"phone-{k % 3}",
                bind_id=uuid.UUID(int=int(rng.integers(1 << 62))),  # (drawn before the noise)
                readings=[
                    {f"aa:bb:cc:00:01:{a:02x}": v + rng.normal(0, 2) for a, v in sig[true].items()}
                    for _ in range(2)
                ],
            )
        )
    return out


def _db_accepted(session) -> dict[int, list[int]]:
    out: dict[int, list[int]] = defaultdict(list)
    for sid, bid in session.execute(
        select(BindRow.space_id, BindRow.id)
        .where(BindRow.status == "accepted", BindRow.space_id.is_not(None))
        .order_by(BindRow.id.desc())
    ):
        out[sid].append(bid)
    return dict(out)


def assert_cache_is_the_database(app) -> None:
    """Validated in a fresh transaction, the cache holds exactly the accepted binds (by
    space, most recent first) with their stored vectors."""
    with app.state.sessionmaker() as s:
        b = s.scalar(select(BuildingRow).where(BuildingRow.name == "tiny"))
        with app.state.pipeline.caches.validated(s, b) as cache:
            assert cache is not None
            assert {k: v for k, v in cache.by_space.items() if v} == _db_accepted(s)
            means = dict(s.execute(select(BindFeatureRow.bind_id, BindFeatureRow.mean)).all())
            for bid, sid in cache.space_of.items():
                row = cache.m.mat[cache.row_of[bid]]
                for ap, v in means[bid].items():
                    assert row[cache.m.aps.column(ap)] == pytest.approx(v), (bid, sid, ap)
                assert int((row > -100).sum()) == len(means[bid])
        s.rollback()


@pytest.fixture(params=["contrast", "thesis"])
def method(request) -> str:
    return request.param


@pytest.fixture
def settings(settings, request):
    """With ``method``: the filter method it names."""
    if "method" not in request.fixturenames:
        return settings
    organic = settings.organic.model_copy(update={"method": request.getfixturevalue("method")})
    return settings.model_copy(update={"organic": organic})


def test_cache_follows_the_database_across_two_processes(imported, app, settings, user_token):
    """Binds alternate between two app instances on one database (two engines: two
    caches, as two server workers): each catches up with the other's binds through the
    status-version delta, after every bind."""
    from server.main import create_app

    other = create_app(settings)
    try:
        with TestClient(app) as c1, TestClient(other) as c2:
            for k, body in enumerate(_stream(24, seed=1)):
                c = (c1, c2)[k % 2 if k < 12 else (k // 3) % 2]
                r = c.post("/v1/binds", json=body, headers=bearer(user_token))
                assert r.status_code == 201, r.text
                assert_cache_is_the_database((app, other)[k % 2])
            assert_cache_is_the_database(app)
            assert_cache_is_the_database(other)
    finally:
        other.state.engine.dispose()


def test_filter_decides_the_same_from_the_cache_as_from_sql(imported, app, post_bind, method):
    """For every space, after a stream with wrong binds: the decision from the cached
    neighbour and context binds equals the decision from SQL (statuses, clusters, scores)."""
    for body in _stream(30, seed=2):
        assert post_bind(body).status_code == 201
    n_rejected = 0
    with app.state.sessionmaker() as s:
        b = s.scalar(select(BuildingRow).where(BuildingRow.name == "tiny"))
        pipeline = app.state.pipeline
        for sp in s.scalars(select(SpaceRow).where(SpaceRow.building_id == b.id)):
            with pipeline.caches.validated(s, b) as cache:
                cached = examine(s, pipeline, sp, cache=cache)
            s.rollback()
            sql = examine(s, pipeline, sp)
            s.rollback()
            if cached.decision is None or sql.decision is None:
                assert cached.decision is sql.decision is None
                continue
            a, d = cached.decision, sql.decision
            assert tuple(a.ids) == tuple(d.ids) and a.reason == d.reason, sp.name
            assert a.accepted.tolist() == d.accepted.tolist(), sp.name
            assert a.labels.tolist() == d.labels.tolist(), sp.name
            np.testing.assert_allclose(a.scores, d.scores, atol=1e-9)
            n_rejected += int((~a.accepted).sum())
    assert n_rejected > 0  # the stream exercises rejections


def _run(app, token: str, building, bodies: list[dict]) -> list[tuple[str, int | None]]:
    from server.auth import create_token

    with TestClient(app) as c:
        with app.state.sessionmaker() as s:
            admin = create_token(s, name="admin-ref", role="admin").token
        r = import_plan(c, bearer(admin), "tiny", building)
        assert r.status_code == 200, r.text
        with app.state.sessionmaker() as s:
            user = create_token(s, name="user-ref", role="user").token
        for body in bodies:
            assert c.post("/v1/binds", json=body, headers=bearer(user)).status_code == 201
    with app.state.sessionmaker() as s:
        return [
            (st_, cl)
            for st_, cl in s.execute(
                select(BindRow.status, BindRow.cluster).order_by(BindRow.id)
            ).all()
        ]


def test_stream_ends_the_same_with_and_without_the_cache(
    settings, tiny_building, tmp_path, monkeypatch
):
    """The whole pipeline (first examination, bounded re-examination of neighbours with
    this transaction's writes over the cache, fingerprints) gives the statuses and
    clusters of the SQL-only pipeline, bind by bind (reference: a SQLite database)."""
    from server.main import create_app
    from server.organic import pipeline as pipeline_module
    from server.settings import Settings

    bodies = _stream(24, seed=3)
    calls = {"overlay": 0}

    class Spy(pipeline_module.CacheInputs):
        def __init__(self, cache, **kw):
            if kw.get("extra"):
                calls["overlay"] += 1
            super().__init__(cache, **kw)

    monkeypatch.setattr(pipeline_module, "CacheInputs", Spy)
    app = create_app(settings)
    try:
        cached = _run(app, "", tiny_building, bodies)
    finally:
        app.state.engine.dispose()
    assert calls["overlay"] > 0  # re-examinations ran from the cache
    ref_app = create_app(
        Settings(
            database_url=f"sqlite:///{tmp_path / 'ref.db'}",
            organic=settings.organic.model_copy(update={"cache": False}),
        )
    )
    assert not ref_app.state.pipeline.caches.enabled
    try:
        reference = _run(ref_app, "", tiny_building, bodies)
    finally:
        ref_app.state.engine.dispose()
    assert cached == reference
    assert any(st_ == "rejected" for st_, _ in reference)


def test_reexamination_sees_this_transactions_writes_over_the_cache(
    imported, app, post_bind, method
):
    """A neighbour re-examined after a space's accepted binds changed in the same
    transaction decides from the cache with those writes over it exactly as from SQL
    (which reads them): here every accepted bind of the space is turned rejected."""
    for body in _stream(20, seed=4):
        assert post_bind(body).status_code == 201
    n_pairs = 0
    pipeline = app.state.pipeline
    with app.state.sessionmaker() as s:
        b = s.scalar(select(BuildingRow).where(BuildingRow.name == "tiny"))
        spaces = {sp.id: sp for sp in s.scalars(select(SpaceRow))}
        accepted = _db_accepted(s)

        def reject_all(sid: int) -> StatusWrites:
            writes = StatusWrites()
            store_statuses(
                s, writes, [StatusChange(bid, "rejected", 1, {}) for bid in accepted[sid]], sid
            )
            s.flush()
            return writes

        for sid in accepted:
            for nid in pipeline.neighbours(s, spaces[sid]):
                if nid not in accepted:
                    continue
                with pipeline.caches.validated(s, b) as cache:
                    writes = reject_all(sid)
                    got = examine(s, pipeline, spaces[nid], cache=cache, writes=writes, extra={})
                s.rollback()
                writes = reject_all(sid)
                want = examine(s, pipeline, spaces[nid], writes=writes)
                s.rollback()
                a, d = got.decision, want.decision
                assert a.accepted.tolist() == d.accepted.tolist(), (sid, nid)
                np.testing.assert_allclose(a.scores, d.scores, atol=1e-9)
                n_pairs += 1
    assert n_pairs > 0


def test_a_building_past_the_bound_is_filtered_from_sql(imported, app, post_bind, monkeypatch):
    """Past ``CACHE_MAX_BINDS`` accepted binds the cache gives up (and frees its rows):
    the pipeline reads from SQL and still decides."""
    bodies = _stream(8, seed=5)
    for body in bodies[:4]:
        assert post_bind(body).status_code == 201
    caches = app.state.pipeline.caches
    caches.max_binds = 2  # (as a server started with OIL_FILTER_CACHE_MAX_BINDS=2 now)
    for body in bodies[4:]:
        assert post_bind(body).status_code == 201
    with app.state.sessionmaker() as s:
        b = s.scalar(select(BuildingRow).where(BuildingRow.name == "tiny"))
        with caches.validated(s, b) as got:
            assert got is None
        cache = caches.caches[b.id]
        assert cache.m.n == 0 and cache.version == -1
        assert s.scalar(select(BindRow.id).where(BindRow.status == "pending")) is None


def test_a_reload_keeps_the_rows_of_transactions_in_flight(imported, app, post_bind):
    """A full reload (another transaction found the cache invalid) while a bind's
    transaction holds an uncommitted row: the row is carried over with its vector, so
    that transaction's later look-up (its re-examination) finds it."""
    for body in _stream(6, seed=6):
        assert post_bind(body).status_code == 201
    caches = app.state.pipeline.caches
    with app.state.sessionmaker() as s:
        b = s.scalar(select(BuildingRow).where(BuildingRow.name == "tiny"))
        with caches.validated(s, b) as cache:
            assert cache is not None
            cache.add_fresh(10**9, {"aa:bb:cc:00:01:ff": -42.0})
            cache.version = -1  # as after a half-applied delta
        s.rollback()
    with app.state.sessionmaker() as s:
        b = s.scalar(select(BuildingRow).where(BuildingRow.name == "tiny"))
        with caches.validated(s, b) as cache:
            assert cache is not None
            row = cache.m.mat[cache.fresh_rows[10**9]]
            assert row[cache.m.aps.column("aa:bb:cc:00:01:ff")] == -42.0
            assert int((row > -100).sum()) == 1
            assert cache.pop_fresh(10**9) is not None and not cache.fresh_means
        s.rollback()
    assert_cache_is_the_database(app)


def test_a_failed_bind_leaves_no_row_in_the_cache(imported, app, post_bind, monkeypatch):
    """A step after the filter fails (a bug: 500): the bind rolls back and its
    uncommitted row leaves the cache."""
    for body in _stream(4, seed=7):
        assert post_bind(body).status_code == 201
    pipeline = app.state.pipeline

    def boom(session, bind):
        raise RuntimeError("after the filter")

    app.state.pipeline = WrappedPipeline(pipeline, after=boom)
    assert post_bind(_stream(5, seed=8)[4]).status_code == 500
    with app.state.sessionmaker() as s:
        b = s.scalar(select(BuildingRow).where(BuildingRow.name == "tiny"))
        cache = pipeline.caches.caches[b.id]
        assert cache.fresh_rows == {} and cache.fresh_means == {}
