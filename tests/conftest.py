"""Shared fixtures: databases on SQLite *and* PostgreSQL, the real app, tokens.

Every database test runs on both back ends: ask for one of the fixtures below and the
test is parametrised ``[sqlite]`` / ``[postgres]``.

``db_backend``
    ``"sqlite"`` or ``"postgres"`` (the parameter).
``db_url``
    An *empty* database (no tables): a tmp-file SQLite URL, or a fresh PostgreSQL
    database. For migration tests.
``migrated_url``
    A database at the newest Alembic revision with no rows. SQLite: a copy of a
    per-session migrated file; PostgreSQL: a per-session migrated database whose tables
    are truncated before each test.
``engine`` / ``session``
    An engine (WAL, foreign keys, busy timeout on SQLite) and a session on ``migrated_url``.
``settings``
    ``server.settings.Settings`` pointing at ``migrated_url``; override fields with
    ``settings.model_copy(update={...})``.
``app``
    ``server.main.create_app(settings)``.
``app_client``
    ``fastapi.testclient.TestClient`` on ``app`` (lifespan run: migrations checked).
``make_token``
    ``make_token(role="user", name=None) -> str``: a clear bearer token for a new user.
``admin_token`` / ``user_token``
    One token of each role; ``auth(token) -> {"Authorization": "Bearer ..."}`` helper.
``tiny_building``
    A hand-checkable two-floor ``oil.floorplan.model.Building`` (three rooms, a
    corridor, a stair) built directly from the model.

PostgreSQL is reached at 127.0.0.1:5432 as user ``postgres``, database ``test``
(override with ``OIL_TEST_PG_URL``). Each xdist worker / session creates its own
databases ``oil_t_<uuid8>_<worker>_{e,m}`` from that connection and drops them at the
end, so parallel runs (and other people's runs) never share state. If PostgreSQL is
unreachable the postgres cases skip with the reason, except when ``CI=true``: then they
fail.

Real data (``/work/shared/data``, ``$OIL_DATA_DIR``): mark a test
``@pytest.mark.data(path, ...)`` with the files or folders it reads (or call
:func:`require_data` inside it). Absent paths skip the test with the reason, except when
``CI=true``: then it fails, as the PostgreSQL cases do.

Hypothesis: the ``ci`` profile (selected when ``CI=true``, or with
``HYPOTHESIS_PROFILE=ci``) is derandomised, so CI runs the same examples every time;
known hard cases are pinned with ``@example`` on the property tests themselves.
"""

from __future__ import annotations

import os
import shutil
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

PG_ADMIN_URL = os.environ.get("OIL_TEST_PG_URL", "postgresql://postgres@127.0.0.1:5432/test")
BACKENDS = ["sqlite", "postgres"]


def _ci() -> bool:
    return os.environ.get("CI", "").lower() == "true"


# --------------------------------------------------------------------------- hypothesis

settings.register_profile(
    "ci", derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile("dev", deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci" if _ci() else "dev"))


# --------------------------------------------------------------------------- real data


def require_data(*paths: Path | str) -> None:
    """Skip (fail under ``CI=true``) unless every path exists."""
    missing = [str(p) for p in paths if not Path(p).exists()]
    if not missing:
        return
    reason = f"real data not found: {', '.join(missing)} (OIL_DATA_DIR / ../shared/data)"
    if _ci():
        pytest.fail(f"{reason} (CI=true: data tests must run)")
    pytest.skip(reason)


def pytest_runtest_setup(item: pytest.Item) -> None:
    for mark in item.iter_markers("data"):
        require_data(*mark.args)


# --------------------------------------------------------------------------- postgres


def _pg_sa_url(dbname: str) -> str:
    from sqlalchemy.engine import make_url

    url = make_url(PG_ADMIN_URL).set(drivername="postgresql+psycopg", database=dbname)
    return url.render_as_string(hide_password=False)


def _pg_admin():
    import psycopg

    return psycopg.connect(
        PG_ADMIN_URL.replace("postgresql+psycopg://", "postgresql://"),
        autocommit=True,
        connect_timeout=3,
    )


class _PgServer:
    """Per-session PostgreSQL databases (created lazily, dropped at the end)."""

    def __init__(self, worker: str) -> None:
        self.prefix = f"oil_t_{uuid.uuid4().hex[:8]}_{worker}"
        self.error: str | None = None
        self.created: list[str] = []
        self.migrated: str | None = None
        try:
            with _pg_admin():
                pass
        except Exception as exc:  # noqa: BLE001 - any failure means "unreachable"
            self.error = f"PostgreSQL unreachable at {PG_ADMIN_URL}: {exc}"

    def require(self) -> None:
        if self.error is None:
            return
        if _ci():
            pytest.fail(f"{self.error} (CI=true: PostgreSQL tests must run)")
        pytest.skip(self.error)

    def database(self, suffix: str) -> str:
        name = f"{self.prefix}_{suffix}"
        with _pg_admin() as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
            conn.execute(f'CREATE DATABASE "{name}"')
        self.created.append(name)
        return name

    def drop_all(self) -> None:
        if self.error is not None:
            return
        with _pg_admin() as conn:
            for name in self.created:
                conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture(scope="session")
def _pg(request: pytest.FixtureRequest) -> Iterator[_PgServer]:
    worker = getattr(request.config, "workerinput", {}).get("workerid", "main")  # xdist
    server = _PgServer(worker)
    yield server
    server.drop_all()


@pytest.fixture(scope="session")
def _pg_empty_db(_pg: _PgServer) -> str:
    _pg.require()
    return _pg.database("e")


@pytest.fixture(scope="session")
def _pg_migrated_db(_pg: _PgServer) -> str:
    _pg.require()
    from server.db import migrate

    name = _pg.database("m")
    migrate(_pg_sa_url(name))
    return name


def _pg_reset_schema(dbname: str) -> None:
    import psycopg

    with psycopg.connect(
        _pg_sa_url(dbname).replace("postgresql+psycopg://", "postgresql://"), autocommit=True
    ) as conn:
        conn.execute("DROP SCHEMA public CASCADE")
        conn.execute("CREATE SCHEMA public")


def _pg_truncate(dbname: str) -> None:
    import psycopg

    with psycopg.connect(
        _pg_sa_url(dbname).replace("postgresql+psycopg://", "postgresql://"), autocommit=True
    ) as conn:
        tables = [
            r[0]
            for r in conn.execute(
                "SELECT tablename FROM pg_tables WHERE schemaname = 'public' "
                "AND tablename <> 'alembic_version'"
            )
        ]
        if tables:
            conn.execute(
                "TRUNCATE " + ", ".join(f'"{t}"' for t in tables) + " RESTART IDENTITY CASCADE"
            )


# --------------------------------------------------------------------------- sqlite


@pytest.fixture(scope="session")
def _sqlite_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from server.db import make_engine, migrate

    path = tmp_path_factory.mktemp("oil_sqlite_template") / "template.db"
    engine = make_engine(f"sqlite:///{path}")
    migrate(engine)
    engine.dispose()  # the last connection's close checkpoints the WAL into the file
    assert not path.with_name(path.name + "-wal").exists()
    return path


# --------------------------------------------------------------------------- public


@pytest.fixture(params=BACKENDS)
def db_backend(request: pytest.FixtureRequest) -> str:
    if request.param == "postgres":
        request.applymarker(pytest.mark.postgres)
    return request.param


@pytest.fixture
def db_url(db_backend: str, tmp_path: Path, request: pytest.FixtureRequest) -> str:
    """An empty database (no tables) on the parametrised back end."""
    if db_backend == "sqlite":
        return f"sqlite:///{tmp_path / 'empty.db'}"
    name = request.getfixturevalue("_pg_empty_db")
    _pg_reset_schema(name)
    return _pg_sa_url(name)


@pytest.fixture
def migrated_url(db_backend: str, tmp_path: Path, request: pytest.FixtureRequest) -> str:
    """A database at the newest revision, with no rows."""
    if db_backend == "sqlite":
        template: Path = request.getfixturevalue("_sqlite_template")
        path = tmp_path / "oil.db"
        shutil.copyfile(template, path)
        return f"sqlite:///{path}"
    name = request.getfixturevalue("_pg_migrated_db")
    _pg_truncate(name)
    return _pg_sa_url(name)


@pytest.fixture
def engine(migrated_url: str):
    from server.db import make_engine

    eng = make_engine(migrated_url)
    yield eng
    eng.dispose()


@pytest.fixture
def session(engine):
    from server.db import make_sessionmaker

    with make_sessionmaker(engine)() as s:
        yield s


@pytest.fixture
def settings(migrated_url: str):
    from server.settings import Settings

    return Settings(database_url=migrated_url)


@pytest.fixture
def app(settings):
    from server.api.deps import wait_for_touches
    from server.main import create_app

    application = create_app(settings)
    yield application
    wait_for_touches()  # a token's last use being recorded lands in this test's database
    application.state.engine.dispose()


@pytest.fixture
def app_client(app) -> Iterator:
    from fastapi.testclient import TestClient

    with TestClient(app, raise_server_exceptions=False) as client:
        yield client


@pytest.fixture
def make_token(app) -> Callable[..., str]:
    """``make_token(role="user", name=None) -> str``: a new user and its clear token."""
    from server.auth import create_token

    def _make(role: str = "user", name: str | None = None) -> str:
        with app.state.sessionmaker() as s:
            return create_token(s, name=name or f"{role}-{uuid.uuid4().hex[:6]}", role=role).token

    return _make


@pytest.fixture
def admin_token(make_token) -> str:
    return make_token("admin")


@pytest.fixture
def user_token(make_token) -> str:
    return make_token("user")


def bearer(token: str) -> dict[str, str]:
    """Authorization header for a bearer token."""
    return {"Authorization": f"Bearer {token}"}


@pytest.fixture
def auth() -> Callable[[str], dict[str, str]]:
    """``auth(token) -> {"Authorization": "Bearer <token>"}``."""
    return bearer


@pytest.fixture
def tiny_building():
    """Two floors: rooms A, B, C on a corridor (doors), a stair linking to floor 2."""
    from shapely.geometry import Polygon

    from oil.floorplan.model import (
        Building,
        Direction,
        Floor,
        Portal,
        PortalKind,
        Space,
        SpaceCategory,
    )

    def box(x0: float, y0: float, x1: float, y1: float) -> Polygon:
        return Polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])

    def space(name: str, code: str, cat: SpaceCategory, poly: Polygon) -> Space:
        c = poly.centroid
        return Space(name=name, type_code=code, category=cat, centroid=(c.x, c.y), polygon=poly)

    f1 = Floor(
        name="1",
        level=1,
        elevation=0.0,
        spaces=(
            space("1-A", "OFF", SpaceCategory.ROOM, box(0, 0, 4, 4)),
            space("1-B", "OFF", SpaceCategory.ROOM, box(4, 0, 8, 4)),
            space("1-C", "CONF", SpaceCategory.ROOM, box(8, 0, 12, 4)),
            space("1-CORR", "CORR", SpaceCategory.CORRIDOR, box(0, 4, 12, 6)),
            space("1-STAIR", "STAIR", SpaceCategory.VERTICAL, box(12, 4, 14, 6)),
        ),
        portals=(
            Portal("1-A", "1-CORR", PortalKind.EXPLICIT, edge_index=2, param=0.5),
            Portal("1-B", "1-CORR", PortalKind.EXPLICIT, edge_index=2, param=0.5),
            Portal("1-C", "1-CORR", PortalKind.EXPLICIT, edge_index=2, param=0.5),
            Portal(
                "1-CORR", "1-STAIR", PortalKind.IMPLICIT, edge_index=1, min_param=0.0, max_param=1.0
            ),
            Portal("1-STAIR", "2-STAIR", PortalKind.STAIR, direction=Direction.UP),
        ),
    )
    f2 = Floor(
        name="2",
        level=2,
        elevation=3.5,
        spaces=(
            space("2-HALL", "LOBBY", SpaceCategory.COMMON, box(0, 0, 12, 6)),
            space("2-STAIR", "STAIR", SpaceCategory.VERTICAL, box(12, 4, 14, 6)),
            Space(
                name="2-AP",
                type_code="ELEC",
                category=SpaceCategory.INACCESSIBLE,
                centroid=(13.0, 1.0),
            ),
        ),
        portals=(Portal("2-STAIR", "1-STAIR", PortalKind.STAIR, direction=Direction.DOWN),),
    )
    return Building(name="tiny", floors=(f1, f2), metadata={"source": "fixture"})
