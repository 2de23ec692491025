"""Alembic is the only way the schema is made: migrating an empty DB yields the ORM."""

from __future__ import annotations

import json
from datetime import UTC, datetime

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import inspect

from server.db import alembic_config, make_engine, migrate
from server.models import Base


def test_migrating_empty_database_yields_exactly_the_orm_metadata(db_url: str) -> None:
    engine = make_engine(db_url)
    try:
        assert inspect(engine).get_table_names() == []
        migrate(engine)
        with engine.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"compare_type": True})
            diffs = compare_metadata(ctx, Base.metadata)
            assert diffs == []
            head = ScriptDirectory.from_config(alembic_config()).get_current_head()
            assert ctx.get_current_revision() == head
        tables = set(inspect(engine).get_table_names())
        assert set(Base.metadata.tables) <= tables
    finally:
        engine.dispose()


def test_upgrade_is_idempotent_and_downgrade_removes_everything(db_url: str) -> None:
    from alembic import command

    from server.db import alembic_config

    engine = make_engine(db_url)
    try:
        migrate(engine)
        migrate(engine)  # already at head: a no-op
        command.downgrade(alembic_config(engine), "base")
        assert set(inspect(engine).get_table_names()) <= {"alembic_version"}
    finally:
        engine.dispose()


#: The types of the current PostgreSQL schema that are not a table's row type (enums,
#: domains, composites: what a downgrade may leave behind).
_PG_TYPES = (
    "SELECT typname FROM pg_type t JOIN pg_namespace n ON n.oid = t.typnamespace"
    " WHERE n.nspname = current_schema() AND t.typtype IN ('e', 'd', 'c') AND t.typrelid = 0"
)


def _schema(engine) -> dict:
    """What the database holds, table by table: columns (type, nullability, default),
    primary key, foreign keys (with ON DELETE), indexes, unique and check constraints."""
    insp = inspect(engine)
    out: dict = {}
    for t in sorted(set(insp.get_table_names()) - {"alembic_version"}):
        fks = [
            (
                fk["name"],
                tuple(fk["constrained_columns"]),
                fk["referred_table"],
                tuple(fk["referred_columns"]),
                (fk.get("options") or {}).get("ondelete"),
            )
            for fk in insp.get_foreign_keys(t)
        ]
        out[t] = {
            "columns": [
                (c["name"], str(c["type"]), c["nullable"], str(c.get("default")))
                for c in insp.get_columns(t)
            ],
            "pk": tuple(insp.get_pk_constraint(t)["constrained_columns"]),
            "fks": sorted(fks, key=repr),
            "indexes": sorted(
                (i["name"], tuple(i["column_names"]), bool(i["unique"]))
                for i in insp.get_indexes(t)
            ),
            "uniques": sorted(
                (u["name"], tuple(u["column_names"])) for u in insp.get_unique_constraints(t)
            ),
            "checks": sorted(
                (c["name"], " ".join(c["sqltext"].split())) for c in insp.get_check_constraints(t)
            ),
        }
    return out


def test_upgrade_downgrade_upgrade_gives_the_same_schema_and_the_models(db_url: str) -> None:
    """head → base → head: the second schema is the first one, column by column, key by
    key and index by index (nothing a downgrade left behind changes it; on PostgreSQL no
    type survives the downgrade), and compare_metadata finds no difference from the
    models."""
    from alembic import command

    engine = make_engine(db_url)
    try:
        migrate(engine)
        first = _schema(engine)
        command.downgrade(alembic_config(engine), "base")
        assert set(inspect(engine).get_table_names()) <= {"alembic_version"}
        if engine.dialect.name == "postgresql":
            with engine.connect() as conn:
                types = conn.exec_driver_sql(_PG_TYPES).scalars().all()
            assert types == []
        migrate(engine)
        assert _schema(engine) == first
        with engine.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"compare_type": True})
            assert compare_metadata(ctx, Base.metadata) == []
    finally:
        engine.dispose()


def test_sqlite_connections_use_wal_and_foreign_keys(tmp_path) -> None:
    engine = make_engine(f"sqlite:///{tmp_path / 'x.db'}", busy_timeout_ms=1234)
    try:
        with engine.connect() as conn:
            assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
            assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
            assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() == 1234
    finally:
        engine.dispose()


def test_concurrent_upgrades_of_one_database_all_succeed(db_url: str) -> None:
    """Several replicas starting at once, as processes (PostgreSQL: advisory lock;
    SQLite: the write lock) and as threads of one process (a process-wide lock)."""
    import subprocess
    import sys
    import threading

    code = "import sys; from server.db import migrate; migrate(sys.argv[1])"
    procs = [
        subprocess.Popen([sys.executable, "-c", code, db_url], stderr=subprocess.PIPE, text=True)
        for _ in range(3)
    ]
    errors = [p.communicate(timeout=120)[1] for p in procs if p.wait(timeout=120) != 0]
    assert errors == []
    thread_errors: list[BaseException] = []

    def work() -> None:
        try:
            migrate(db_url)
        except BaseException as exc:  # noqa: BLE001 - collected for the assertion
            thread_errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not any(t.is_alive() for t in threads), "a thread never finished"
    assert thread_errors == []
    engine = make_engine(db_url)
    try:
        with engine.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"compare_type": True})
            assert compare_metadata(ctx, Base.metadata) == []
    finally:
        engine.dispose()


def _insert(conn, name: str, *records: dict) -> None:
    """Rows into a table of an older revision (no ORM: the models are the newest)."""
    from datetime import datetime

    from sqlalchemy import JSON, Boolean, DateTime, Uuid, column, insert, table

    types = {"client_uuid": Uuid(), "filter_details": JSON(), "mean": JSON(), "counts": JSON()}
    types |= {"metadata_json": JSON(), "orphaned": Boolean()}
    cols = [
        column(k, types.get(k, DateTime(timezone=True) if isinstance(v, datetime) else None))
        for k, v in records[0].items()
    ]
    conn.execute(insert(table(name, *cols)), list(records))


def _two_binds_sharing_a_scan(conn) -> None:
    """At revision 0003: binds 1 and 2 both linked to scan 2 (and each to one more)."""
    import uuid
    from datetime import UTC, datetime

    now = datetime(2026, 1, 5, 9, tzinfo=UTC)
    _insert(conn, "users", {"id": 1, "name": "u", "role": "user", "created_at": now})
    _insert(
        conn, "devices", {"id": 1, "user_id": 1, "client_id": "d", "model": "m", "created_at": now}
    )
    building = {"id": 1, "name": "b", "plan_version": 1, "metadata_json": {}}
    _insert(conn, "buildings", {**building, "created_at": now, "updated_at": now})
    scan = {"device_id": 1, "timestamp": now, "received_at": now}
    _insert(conn, "scans", *({"id": i, **scan} for i in (1, 2, 3)))
    bind = {"user_id": 1, "device_id": 1, "building_id": 1, "space_name": "s"}
    bind |= {"start_time": now, "end_time": now, "received_at": now, "status": "accepted"}
    bind |= {"filter_details": {}, "orphaned": False}
    _insert(conn, "binds", *({"id": b, "client_uuid": uuid.uuid4(), **bind} for b in (1, 2)))
    features = {"n_scans": 2, "mean": {}, "counts": {}}
    _insert(conn, "bind_features", *({"bind_id": b, **features} for b in (1, 2)))
    links = ((1, 1), (1, 2), (2, 2), (2, 3))
    _insert(conn, "bind_scans", *({"bind_id": b, "scan_id": s} for b, s in links))


def test_0005_keeps_each_scan_with_its_earliest_bind(db_url: str) -> None:
    """Links made before scans had owners (the same uploads behind two binds) are
    resolved on upgrade: the earliest bind keeps the scan, the later bind loses the link
    and its stored features (recomputed on next use); then the index is unique."""
    from sqlalchemy import text
    from sqlalchemy.exc import IntegrityError

    engine = make_engine(db_url)
    try:
        migrate(engine, "0003")
        with engine.begin() as c:
            _two_binds_sharing_a_scan(c)
        migrate(engine)
        with engine.begin() as c:
            links = c.execute(text("SELECT bind_id, scan_id FROM bind_scans ORDER BY scan_id"))
            assert [tuple(r) for r in links] == [(1, 1), (1, 2), (2, 3)]
            assert list(c.scalars(text("SELECT bind_id FROM bind_features"))) == [1]
        with pytest.raises(IntegrityError), engine.begin() as c:
            _insert(c, "bind_scans", {"bind_id": 1, "scan_id": 3})
    finally:
        engine.dispose()


def test_0006_carries_stored_diagrams_to_cell_rows_and_back(db_url: str) -> None:
    """0006 turns each floor's Voronoi JSON into one row per space; downgrading rebuilds it."""
    from alembic import command
    from sqlalchemy import text

    engine = make_engine(db_url)
    state = {"bound": ["a"], "site": {"a": "a", "b": "a", "c": None}}
    try:
        migrate(engine, "0003")
        with engine.begin() as conn:
            conn.execute(
                text(
                    "INSERT INTO buildings (id, name, plan_version, metadata_json, created_at,"
                    " updated_at) VALUES (1, 'b', 1, '{}', :t, :t)"
                ),
                {"t": datetime(2026, 1, 1, tzinfo=UTC)},
            )
            conn.execute(
                text(
                    "INSERT INTO floors (id, building_id, name, level, elevation)"
                    " VALUES (7, 1, 'F', 0, 0.0)"
                )
            )
            conn.execute(
                text(
                    "INSERT INTO organic_floor_state (floor_id, building_id, fingerprint_version,"
                    " coverage_version, voronoi, updated_at) VALUES (7, 1, 0, 3, :v, :t)"
                ),
                {"v": json.dumps(state), "t": datetime(2026, 1, 1, tzinfo=UTC)},
            )
        migrate(engine)
        with engine.connect() as conn:
            rows = conn.execute(
                text("SELECT space, site, bound FROM organic_voronoi_cells WHERE floor_id = 7")
            ).all()
        assert sorted((r[0], r[1], bool(r[2])) for r in rows) == [
            ("a", "a", True),
            ("b", "a", False),
            ("c", None, False),
        ]
        command.downgrade(alembic_config(engine), "0003")
        with engine.connect() as conn:
            back = conn.execute(
                text("SELECT voronoi FROM organic_floor_state WHERE floor_id = 7")
            ).scalar()
        assert (json.loads(back) if isinstance(back, str) else back) == state
    finally:
        engine.dispose()


def test_0008_gives_unusable_floor_elevations_the_import_fallback(db_url: str) -> None:
    """Elevations stored before validation refused them (NaN on PostgreSQL, ±inf, out of
    range) become level x 3.5 m; usable ones are kept."""
    from sqlalchemy import text

    engine = make_engine(db_url)
    bad = [float("inf"), float("-inf"), 1e12, -20_000.0]
    if engine.dialect.name == "postgresql":
        bad.append(float("nan"))
    elevations = [7.0, -4.5, *bad]
    try:
        migrate(engine, "0007")
        with engine.begin() as conn:
            conn.execute(
                text(
                    "INSERT INTO buildings (id, name, plan_version, metadata_json, created_at,"
                    " updated_at) VALUES (1, 'b', 1, '{}', :t, :t)"
                ),
                {"t": datetime(2026, 1, 1, tzinfo=UTC)},
            )
            for i, e in enumerate(elevations):
                conn.execute(
                    text(
                        "INSERT INTO floors (id, building_id, name, level, elevation)"
                        " VALUES (:i, 1, :n, :lv, :e)"
                    ),
                    {"i": i + 1, "n": f"F{i}", "lv": i - 1, "e": e},
                )
        migrate(engine)
        with engine.connect() as conn:
            got = conn.execute(text("SELECT level, elevation FROM floors ORDER BY id")).all()
        assert [e for _, e in got] == [7.0, -4.5, *(3.5 * lv for lv, _ in got[2:])]
        assert len(got) == len(elevations)
    finally:
        engine.dispose()


def test_0010_marks_floors_built_before_form_2_stale(db_url: str) -> None:
    """A document stored at 0009 (form 1 only) is marked stale, kept, and unclaimed."""
    from sqlalchemy import text

    engine = make_engine(db_url)
    t = {"t": datetime(2026, 1, 1, tzinfo=UTC)}
    try:
        migrate(engine, "0009")
        with engine.begin() as conn:
            conn.execute(
                text(
                    "INSERT INTO buildings (id, name, plan_version, metadata_json, created_at,"
                    " updated_at) VALUES (1, 'b', 2, '{}', :t, :t)"
                ),
                t,
            )
            conn.execute(
                text(
                    "INSERT INTO floors (id, building_id, name, level, elevation)"
                    " VALUES (1, 1, 'F', 0, 0)"
                )
            )
            conn.execute(
                text(
                    "INSERT INTO cell_fingerprints (floor_id, building_id, survey_version, version,"
                    " built_survey_version, built_plan_version, doc_gz, summary, updated_at)"
                    " VALUES (1, 1, 3, 4, 3, 2, :doc, '{}', :t)"
                ),
                {**t, "doc": b"gz"},
            )
        migrate(engine)
        with engine.connect() as conn:
            got = conn.execute(
                text(
                    "SELECT built_survey_version, version, doc_gz, doc_compact_gz, build_owner"
                    " FROM cell_fingerprints"
                )
            ).one()
        assert tuple(got) == (None, 4, b"gz", None, None)
    finally:
        engine.dispose()


def test_0011_keeps_old_tokens_working_gives_them_an_id_and_downgrades(db_url: str) -> None:
    """Tokens stored at 0010 (``oil_`` + 43 characters) authenticate after 0011, never
    expire, and each got a distinct public id of ``[a-z0-9]{8}``; downgrading to 0010
    keeps them (and their hashes)."""
    import re

    from alembic import command
    from sqlalchemy import text

    from server.auth import authenticate, hash_token
    from server.db import make_sessionmaker

    engine = make_engine(db_url)
    t = datetime(2026, 1, 1, tzinfo=UTC)
    tokens = [f"oil_{c * 43}" for c in "abc"]
    try:
        migrate(engine, "0010")
        with engine.begin() as conn:
            _insert(conn, "users", {"id": 1, "name": "old", "role": "user", "created_at": t})
            _insert(
                conn,
                "api_tokens",
                *(
                    {
                        "id": i + 1,
                        "user_id": 1,
                        "token_hash": hash_token(tok),
                        "created_at": t,
                        "revoked": i == 2,
                    }
                    for i, tok in enumerate(tokens)
                ),
            )
        migrate(engine)
        with engine.connect() as conn:
            rows = conn.execute(
                text("SELECT token_id, expires_at, last_used_at, label FROM api_tokens ORDER BY id")
            ).all()
        ids = [r[0] for r in rows]
        assert all(re.fullmatch(r"[a-z0-9]{8}", i) for i in ids) and len(set(ids)) == 3
        assert [tuple(r[1:]) for r in rows] == [(None, None, None)] * 3
        with make_sessionmaker(engine)() as s:
            assert [getattr(authenticate(s, tok), "name", None) for tok in tokens] == [
                "old",
                "old",
                None,  # revoked stays revoked
            ]
        command.downgrade(alembic_config(engine), "0010")
        with engine.connect() as conn:
            hashes = conn.execute(text("SELECT token_hash FROM api_tokens ORDER BY id")).scalars()
            assert list(hashes) == [hash_token(tok) for tok in tokens]
        cols = {c["name"] for c in inspect(engine).get_columns("api_tokens")}
        assert cols == {"id", "user_id", "token_hash", "created_at", "revoked"}
    finally:
        engine.dispose()
