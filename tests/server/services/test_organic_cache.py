"""The accepted-bind cache of the bind pipeline (server/services/organic.py): its view is
the database's accepted binds after every bind, also when another process (another
engine, hence another cache) stored binds in between, and the filter decides the same
from it as from SQL."""

from __future__ import annotations

import uuid
from collections import defaultdict
from dataclasses import replace
from datetime import timedelta

import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from server.models import BindFeatureRow, BindRow, BuildingRow, SpaceRow
from server.services import organic
from tests.conftest import bearer
from tests.server.conftest import T0, iso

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
            {
                "id": str(uuid.UUID(int=int(rng.integers(1 << 62)))),
                "building": "tiny",
                "space": claim,
                "start": iso(t),
                "end": iso(t + timedelta(seconds=30)),
                "device": {"client_id": f"phone-{k % 3}", "model": "Pixel 7"},
                "scans": [
                    {
                        "timestamp": iso(t + timedelta(seconds=10 * i)),
                        "readings": [
                            {"bssid": f"aa:bb:cc:00:01:{a:02x}", "rssi": v + rng.normal(0, 2)}
                            for a, v in sig[true].items()
                        ],
                    }
                    for i in range(2)
                ],
            }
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
        cache = organic.building_cache(s, b)
        assert cache is not None
        try:
            assert {k: v for k, v in cache.by_space.items() if v} == _db_accepted(s)
            means = dict(s.execute(select(BindFeatureRow.bind_id, BindFeatureRow.mean)).all())
            for bid, sid in cache.space_of.items():
                row = cache.mat[cache.row_of[bid]]
                for ap, v in means[bid].items():
                    assert row[cache.col[ap]] == pytest.approx(v), (bid, sid, ap)
                assert int((row > -100).sum()) == len(means[bid])
        finally:
            cache.lock.release()
        s.rollback()


@pytest.fixture(params=["contrast", "thesis"])
def method(request, monkeypatch) -> str:
    monkeypatch.setattr(organic, "CONFIG", replace(organic.CONFIG, method=request.param))
    return request.param


def test_cache_follows_the_database_across_two_processes(
    imported, app, settings, user_token, method
):
    """Binds alternate between two app instances on one database (two engines: two
    caches, as two server workers): each catches up with the other's binds through the
    status-version delta, after every bind."""
    from server.main import create_app

    other = create_app(settings)
    try:
        with TestClient(app) as c1, TestClient(other) as c2:
            for k, body in enumerate(_stream(30, seed=1)):
                c = (c1, c2)[k % 2 if k < 16 else (k // 3) % 2]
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
    for body in _stream(40, seed=2):
        assert post_bind(body).status_code == 201
    n_rejected = 0
    with app.state.sessionmaker() as s:
        b = s.scalar(select(BuildingRow).where(BuildingRow.name == "tiny"))
        for sp in s.scalars(select(SpaceRow).where(SpaceRow.building_id == b.id)):
            cache = organic.building_cache(s, b)
            try:
                cached = organic.examine_space(s, space=sp, config=organic.CONFIG, cache=cache)
            finally:
                cache.lock.release()
            s.rollback()
            sql = organic.examine_space(s, space=sp, config=organic.CONFIG)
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
