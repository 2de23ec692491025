"""The FastAPI application factory.

``create_app(settings)`` builds the app on its own engine; with
``settings.migrate_on_start`` (the default) the database is upgraded to the newest Alembic
revision when the app starts (``oil serve`` migrates before starting, too).
``uvicorn server.main:app`` serves an app built from the ``OIL_*`` environment.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from sqlalchemy import Engine
from starlette.concurrency import run_in_threadpool
from starlette.middleware.gzip import GZipMiddleware

from server.api.main import api_router
from server.api.responses import install_openapi
from server.db import (
    engine_from_settings,
    head_revision,
    is_sqlite,
    make_sessionmaker,
    migrate,
    revision_problem,
)
from server.deadlines import (
    BodyReadTimeoutMiddleware,
    RequestDeadlineMiddleware,
    exit_after_shutdown,
)
from server.health import ReadinessProbe
from server.metrics import Metrics
from server.middleware import BodySizeLimitMiddleware, RejectNulMiddleware
from server.organic.config import check_filter_settings
from server.organic.pipeline import BindPipeline
from server.problems import install_problem_handlers
from server.request_log import InFlight, RequestLogMiddleware
from server.services.calibration import CalibrationCache
from server.services.cell_builds import CellBuilder
from server.services.cell_process import ProcessRunner
from server.services.cell_process import shared as shared_database
from server.settings import Settings, get_settings
from server.web import install_web

log = logging.getLogger("oil.server")

DESCRIPTION = """\
OIL — Organic Indoor Location. Upload WiFi scans and interval *binds* ("I am in this
space, since T1 until T2"), read buildings, floors and spaces (GeoJSON, local metres);
admins import floor plans. Auth: `Authorization: Bearer <token>` (`oil admin
create-token`). Errors are `application/problem+json` naming the offending field.
"""


def create_app(settings: Settings | None = None) -> FastAPI:
    """A new OIL app on its own engine and session factory."""
    settings = settings or get_settings()
    engine = engine_from_settings(settings)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        if settings.migrate_on_start:
            await run_in_threadpool(migrate, engine)
        else:
            await run_in_threadpool(warn_if_not_migrated, read_engine)
        if settings.cells.background:
            app.state.cell_builder.start()  # its first pass picks up what a crash left stale
        try:
            yield
        finally:
            await app.state.in_flight.drained(1.0)  # cancelled requests send their 503
            await run_in_threadpool(app.state.cell_builder.stop)
            engine.dispose()
            read_engine.dispose()
            if app.state.exit_after_shutdown:
                exit_after_shutdown(grace=1.0)

    app = FastAPI(
        title="OIL",
        version="1",
        summary="Organic Indoor Location service",
        description=DESCRIPTION,
        lifespan=lifespan,
        docs_url=None,  # served by install_web from the vendored Swagger UI (no CDN)
        redoc_url=None,  # ReDoc would load its script from a CDN
    )
    app.state.settings = settings
    # `oil serve` (and its workers) end the process at most a second after shutdown, even
    # if a worker thread still waits on a frozen database (server/deadlines.py).
    app.state.exit_after_shutdown = False
    # The bind pipeline (filter, fingerprints, coverage; route networks on import), built
    # once; absent when derived state is switched off.
    check_filter_settings(settings.organic)
    app.state.pipeline = (
        BindPipeline.from_settings(settings.organic) if settings.derived_state else None
    )
    app.state.calibration_cache = CalibrationCache()  # per-device-model transforms, §4.4.1
    app.state.engine = engine
    app.state.sessionmaker = make_sessionmaker(engine)
    # Reads on SQLite use deferred transactions on their own engine (WAL snapshot: they
    # neither wait for nor block a writer); elsewhere the one engine serves both.
    read_engine = (
        engine_from_settings(settings, immediate=False)
        if is_sqlite(settings.database_url)
        else engine
    )
    app.state.read_engine = read_engine
    app.state.read_sessionmaker = make_sessionmaker(read_engine)
    # Cell fingerprints are built after commit by this background builder, never on a read
    # (server/services/cell_builds.py); started by the lifespan unless OIL_CELLS_BACKGROUND
    # is off; each build runs in a child process (server/services/cell_process.py) unless
    # OIL_CELLS_PROCESS is off or the database is in memory.
    runner = (
        ProcessRunner(settings)
        if settings.cells.process and shared_database(settings.database_url)
        else None
    )
    app.state.cell_builder = CellBuilder(
        app.state.read_sessionmaker, app.state.sessionmaker, settings.cells, runner=runner
    )
    install_problem_handlers(app)
    install_openapi(app)  # every error response documented as a Problem
    app.add_middleware(BodySizeLimitMiddleware, max_bytes=settings.max_body_bytes)
    app.add_middleware(RejectNulMiddleware)
    app.add_middleware(GZipMiddleware, minimum_size=1024)  # fingerprints, routes travel gzipped
    install_operations(app, settings)
    app.include_router(api_router)
    install_web(app)  # the map at /ui, /docs, security headers (server/web)
    return app


def warn_if_not_migrated(engine: Engine) -> None:
    """With ``OIL_MIGRATE_ON_START=false``: log an error when the database is not at this
    code's revision (every request would fail on a missing column; ``/readyz`` says 503
    until it is). A database that cannot be reached now is left to readiness."""
    try:
        with engine.connect() as conn:
            why = revision_problem(conn)
    except Exception:  # noqa: BLE001 - unreachable now: readiness reports it
        return
    if why is not None:
        log.error("%s; /readyz answers 503 until it is migrated", why)


def install_operations(app: FastAPI, settings: Settings) -> None:
    """Readiness, metrics and the outer middleware (outermost last): body read timeout,
    request deadline (admin imports and readiness have bounds of their own), request
    id + log + metrics + the 500 problem (server/request_log.py)."""
    head_revision()  # read migrations/ once now, not in the first readiness check
    app.state.readiness = ReadinessProbe(app.state.read_engine)
    app.state.metrics = Metrics() if settings.metrics else None
    app.add_middleware(BodyReadTimeoutMiddleware, seconds=settings.body_read_timeout)
    app.add_middleware(
        RequestDeadlineMiddleware,
        seconds=settings.request_timeout,
        exempt=("/v1/admin/", "/readyz"),  # import budget; readiness answers within 1 s
    )
    app.state.in_flight = InFlight()
    app.add_middleware(
        RequestLogMiddleware, registry=app.state.metrics, in_flight=app.state.in_flight
    )


def worker_app() -> FastAPI:
    """The app of one ``oil serve --workers N`` worker process: settings and logging from
    the environment (``oil serve`` hands its own to the workers that way)."""
    from server.logs import configure_logging

    settings = get_settings()
    configure_logging(settings.log_format, settings.log_level)
    app = create_app(settings)
    app.state.exit_after_shutdown = True
    return app


def __getattr__(name: str) -> FastAPI:
    # ``uvicorn server.main:app``: build the app lazily from the environment.
    if name == "app":
        return create_app()
    raise AttributeError(name)
