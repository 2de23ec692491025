"""Cell fingerprints built after commit (server/services/cell_builds.py): reads never build,
a burst is one build, a crash before the build is picked up, two builders never build one
floor twice nor clobber each other, a failed build backs off; both wire forms are served.
SQLite and PostgreSQL (the fixtures' parametrisation)."""

from __future__ import annotations

import threading
import time
from datetime import timedelta

import numpy as np
import pytest
from sqlalchemy import select, update

from oil.fingerprint.cells import CellFingerprints
from server.models import utcnow
from server.services import cell_builds as cb
from server.settings import CellSettings
from server.survey_models import CellFingerprintRow
from tests.server.api.routes.test_surveys import get_cells, post_survey, survey_body

__all__ = ["post_survey"]  # a fixture

COMPACT = "application/vnd.oil.cell-fingerprints.v2+json"


@pytest.fixture
def settings(settings):
    """No builder thread: the tests drive builds themselves."""
    return settings.model_copy(update={"cells": CellSettings(background=False)})


def row(app) -> CellFingerprintRow:
    with app.state.sessionmaker() as s:
        r = s.scalars(select(CellFingerprintRow)).one()
        s.expunge(r)
        return r


def builder(app, owner: str) -> cb.CellBuilder:
    return cb.CellBuilder(
        app.state.read_sessionmaker, app.state.sessionmaker, app.state.settings.cells, owner=owner
    )


def test_a_read_never_builds(imported, post_survey, app, app_client, auth, user_token):
    assert post_survey(survey_body(1)).status_code == 201
    r = get_cells(app_client, auth, user_token)
    assert r.status_code == 503 and r.headers["content-type"].startswith("application/problem")
    assert r.json()["type"].endswith(":cells-building") and r.json()["field"] == "query.floor"
    assert int(r.headers["Retry-After"]) >= 1 and row(app).doc_gz is None
    assert app.state.cell_builder.drain() == 1
    first = get_cells(app_client, auth, user_token)
    assert first.status_code == 200 and first.headers["OIL-Cells-Stale"] == "false"
    assert post_survey(survey_body(2)).status_code == 201
    stale = get_cells(app_client, auth, user_token)  # the last built one, not rebuilt
    assert stale.status_code == 200 and stale.headers["OIL-Cells-Stale"] == "true"
    assert stale.headers["ETag"] == first.headers["ETag"] and stale.json()["surveys"] == 1
    r304 = get_cells(app_client, auth, user_token, etag=first.headers["ETag"])
    assert r304.status_code == 304
    assert row(app).version == 1 and app.state.cell_builder.drain() == 1
    new = get_cells(app_client, auth, user_token, etag=first.headers["ETag"])
    assert new.status_code == 200 and new.json()["version"] == 2 and new.json()["surveys"] == 2


def test_a_burst_of_surveys_is_one_build(imported, post_survey, app):
    for seed in (1, 2, 3, 4):
        assert post_survey(survey_body(seed)).status_code == 201
    assert app.state.cell_builder.drain() == 1
    r = row(app)
    assert r.version == 1 and r.built_survey_version == r.survey_version == 4
    assert r.summary["surveys"] == 4 and r.build_owner is None
    assert app.state.cell_builder.drain() == 0  # nothing stale


def test_a_crash_before_the_build_is_picked_up_by_the_next_builder(imported, post_survey, app):
    assert post_survey(survey_body(1)).status_code == 201  # committed; no builder ran
    later = builder(app, "restarted")  # e.g. the process restarted, or another worker
    later.start()
    try:
        t_end = time.monotonic() + 30
        while later.builds == 0 and time.monotonic() < t_end:
            time.sleep(0.05)
    finally:
        later.stop()
    assert later.builds == 1 and row(app).version == 1


def test_two_builders_never_build_a_floor_twice(imported, post_survey, app, monkeypatch):
    assert post_survey(survey_body(1)).status_code == 201
    entered, go = threading.Event(), threading.Event()
    real = cb.cf.build_document

    def slow(*args, **kwargs):
        entered.set()
        assert go.wait(30)
        return real(*args, **kwargs)

    monkeypatch.setattr(cb.cf, "build_document", slow)
    a, b = builder(app, "worker-a"), builder(app, "worker-b")
    out: list[tuple[int, int]] = []
    t = threading.Thread(target=lambda: out.append(a.run_once(raise_errors=True)))
    t.start()
    assert entered.wait(30)
    assert b.run_once(raise_errors=True) == (0, 1)  # a holds the floor: b skips it
    assert row(app).build_owner == "worker-a"
    go.set()
    t.join(30)
    assert out == [(1, 0)] and row(app).version == 1 and row(app).build_owner is None


def test_a_floor_built_meanwhile_is_not_claimed_again(imported, post_survey, app, monkeypatch):
    """The race CI met: builder b lists the floor as stale, builder a builds and stores it,
    then b's claim must fail (not stale any more) instead of storing a needless version 2."""
    assert post_survey(survey_body(1)).status_code == 201
    a, b = builder(app, "worker-a"), builder(app, "worker-b")
    real = cb.pending_floors
    listed: list[list[int]] = []

    def listed_then_built(session):
        floors = real(session)
        listed.append(floors)
        monkeypatch.setattr(cb, "pending_floors", real)
        assert a.run_once(raise_errors=True) == (1, 0)  # a stores it between b's steps
        return floors

    monkeypatch.setattr(cb, "pending_floors", listed_then_built)
    assert b.run_once(raise_errors=True) == (0, 1)  # listed, then found fresh: no build
    assert listed == [[row(app).floor_id]] and b.builds == 0
    r = row(app)
    assert r.version == 1 and r.build_owner is None and r.built_survey_version == 1
    assert b.drain() == 0


def test_a_builder_that_lost_its_claim_stores_nothing(imported, post_survey, app):
    assert post_survey(survey_body(1)).status_code == 201
    with app.state.sessionmaker() as s:
        assert cb.claim(s, floor_id=row(app).floor_id, owner="crashed", lease=600)
        assert not cb.claim(s, floor_id=row(app).floor_id, owner="other", lease=600)
        s.execute(update(CellFingerprintRow).values(build_until=utcnow() - timedelta(seconds=1)))
        s.commit()
    assert builder(app, "taker").run_once(raise_errors=True) == (1, 0)  # lease expired
    taken = row(app)
    assert post_survey(survey_body(2)).status_code == 201
    late = cb.build_floor(
        app.state.read_sessionmaker,
        app.state.sessionmaker,
        floor_id=taken.floor_id,
        owner="crashed",
        cells=app.state.settings.cells,
    )
    after = row(app)
    assert late is None and after.version == 1 and after.doc_gz == taken.doc_gz


def test_a_failed_build_backs_off(imported, post_survey, app, monkeypatch):
    assert post_survey(survey_body(1)).status_code == 201

    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(cb.cf, "build_document", broken)
    app.state.cell_builder.runner = None  # in this thread: the patched build
    with pytest.raises(RuntimeError, match="boom"):
        app.state.cell_builder.drain()
    r = row(app)
    assert r.build_owner == app.state.cell_builder.owner and r.build_until > utcnow()
    assert builder(app, "other").run_once() == (0, 1)  # held for the back-off
    assert r.doc_gz is None and r.version == 0


def test_no_route_network_is_stored_and_answered_409(
    no_derived_hooks, imported, post_survey, app, app_client, auth, user_token
):
    assert post_survey(survey_body(1)).status_code == 201
    assert app.state.cell_builder.drain() == 0  # refused: recorded, not retried
    r = get_cells(app_client, auth, user_token)
    assert r.status_code == 409 and r.json()["type"].endswith(":no-route-network")
    assert row(app).summary["code"] == "no-route-network"


def test_both_wire_forms_are_negotiated(imported, post_survey, app, app_client, auth, user_token):
    for seed in (1, 2):
        assert post_survey(survey_body(seed)).status_code == 201
    app.state.cell_builder.drain()
    dense = get_cells(app_client, auth, user_token)  # an old client: form 1
    assert dense.headers["content-type"] == "application/json" and "wire" not in dense.json()
    small = get_cells(app_client, auth, user_token, compact=True)
    assert small.headers["content-type"] == COMPACT and small.json()["wire"] == 2
    assert small.headers["ETag"] != dense.headers["ETag"] and "Accept" in small.headers["Vary"]
    a, b = (CellFingerprints.from_wire(r.json()) for r in (dense, small))
    assert a.ap_ids == b.ap_ids and a.version == b.version == small.json()["version"]
    np.testing.assert_allclose(b.mu, a.mu, atol=0.1 + 1e-4)
    np.testing.assert_allclose(b.weight, a.weight)
    again = get_cells(app_client, auth, user_token, etag=small.headers["ETag"], compact=True)
    assert again.status_code == 304
    other = get_cells(app_client, auth, user_token, etag=small.headers["ETag"])
    assert other.status_code == 200  # the compact ETag does not name form 1


def test_a_build_in_the_child_process_stores_what_the_thread_builds(
    imported, post_survey, app, app_client, auth, user_token
):
    from server.services.cell_process import ProcessRunner

    runner = app.state.cell_builder.runner
    assert isinstance(runner, ProcessRunner)  # the default on a database file or server
    for seed in (1, 2):
        assert post_survey(survey_body(seed)).status_code == 201
    assert app.state.cell_builder.drain() == 1  # in the child
    r = row(app)
    assert r.version == 1 and r.summary["surveys"] == 2 and r.summary["cpu_s"] > 0
    with app.state.read_sessionmaker() as rs:
        here = cb.build_values(
            rs,
            building=rs.get(cb.BuildingRow, r.building_id),
            floor=rs.get(cb.FloorRow, r.floor_id),
            cells=app.state.settings.cells,
            version=1,
        )
    assert (here["doc_gz"], here["doc_compact_gz"]) == (r.doc_gz, r.doc_compact_gz)
    again = runner(r.building_id, r.floor_id, 1)  # the same child, its cells memo kept
    assert again["doc_gz"] == r.doc_gz
    with pytest.raises(LookupError):
        runner(r.building_id, r.floor_id + 1000, 2)
    assert get_cells(app_client, auth, user_token).json()["version"] == 1


@pytest.mark.parametrize(
    ("url", "shared"),
    [("sqlite:///x.db", True), ("sqlite://", False), ("sqlite:///:memory:", False),
     ("sqlite:///file:x?mode=memory&uri=true", False), ("postgresql+psycopg://h/db", True)],
)  # fmt: skip
def test_builds_run_in_a_child_unless_the_database_is_in_memory(url, shared):
    from server.services.cell_process import shared as shared_database

    assert shared_database(url) is shared


class FakeWake:
    """An event whose ``wait`` answers from a script (True: a commit came)."""

    def __init__(self, answers: list[bool]) -> None:
        self.answers, self.timeouts = list(answers), []

    def wait(self, timeout: float) -> bool:
        self.timeouts.append(timeout)
        return self.answers.pop(0) if self.answers else False

    def clear(self) -> None:
        pass

    def set(self) -> None:
        pass


def test_the_builder_waits_for_a_burst_to_end():
    b = cb.CellBuilder(None, None, CellSettings(build_delay=2.0, build_max_delay=60.0))  # type: ignore[arg-type]
    b._wake = FakeWake([True, True, True])  # three more commits, then quiet
    assert b._settle() is True
    assert len(b._wake.timeouts) == 4 and max(b._wake.timeouts) <= 2.0
    b._wake, b.cells = FakeWake([True] * 1000), CellSettings(build_delay=2.0, build_max_delay=0.0)
    assert b._settle() is True and b._wake.timeouts == []  # a steady stream: no wait past max
    b._stop.set()
    b._wake, b.cells = FakeWake([True]), CellSettings(build_delay=2.0, build_max_delay=60.0)
    assert b._settle() is False  # stopped meanwhile


class BlockingRunner:
    """A runner whose build waits until it is closed, then fails as the real one does when
    its child is ended (``BrokenProcessPool``)."""

    def __init__(self) -> None:
        self.started, self.closed = threading.Event(), threading.Event()

    def __call__(self, building_id: int, floor_id: int, version: int) -> dict:
        from concurrent.futures.process import BrokenProcessPool

        self.started.set()
        self.closed.wait(60)
        raise BrokenProcessPool("the child process was ended")

    def close(self) -> None:
        self.closed.set()


def test_a_stop_during_a_build_abandons_it_and_releases_the_claim(
    imported, post_survey, app, caplog
):
    """SIGTERM while a floor builds: the shutdown waited 10 s for the build, then 5 s for
    the child, logged the abandonment as a failed build (a traceback) and held the claim
    for a poll interval as a back-off (past Docker's 10 s stop timeout: SIGKILL, and the
    claim held for the whole lease)."""
    assert post_survey(survey_body(1)).status_code == 201
    runner = BlockingRunner()
    cells = CellSettings(background=True, build_delay=0.0, poll_seconds=120.0)
    b = cb.CellBuilder(
        app.state.read_sessionmaker, app.state.sessionmaker, cells, owner="a", runner=runner
    )
    b.start()
    assert runner.started.wait(30)
    assert row(app).build_owner == "a"
    t0 = time.monotonic()
    with caplog.at_level("INFO", logger="oil.cells"):
        b.stop()
    assert time.monotonic() - t0 < 3.0
    r = row(app)
    assert r.build_owner is None and r.build_until is None and r.doc_gz is None  # released
    assert not [rec for rec in caplog.records if rec.levelname == "ERROR"]
    assert any("abandoned at shutdown" in m for m in caplog.messages)
    assert builder(app, "b").drain(timeout=10) == 1  # the next start builds it at once


def test_closing_the_process_runner_ends_a_build_in_progress(tmp_path):
    """What stop() relies on: ``ProcessRunner.close`` ends a busy child at once, and the
    build's wait raises instead of waiting for it."""
    from concurrent.futures.process import BrokenProcessPool

    from server.services import cell_process

    pool = cell_process._pool(0)
    busy = pool.submit(time.sleep, 60)
    deadline = time.monotonic() + 30
    while not busy.running() and time.monotonic() < deadline:
        time.sleep(0.05)
    t0 = time.monotonic()
    cell_process.ProcessRunner(None).close()  # type: ignore[arg-type]
    with pytest.raises(BrokenProcessPool):
        busy.result(10)
    assert time.monotonic() - t0 < 5.0
