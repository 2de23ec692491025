"""``oil serve``: migrate the database to the newest revision, then serve the API."""

from __future__ import annotations

import errno
import socket
from pathlib import Path

import click


def port_in_use(host: str, port: int) -> bool:
    """True if something already listens on ``host:port``; any other reason the address
    cannot be listened on (an unknown host, an address not on this machine, a port below
    1024 without the right) is a one-line :class:`click.ClickException` saying which."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                return True
            reason = exc.strerror or str(exc)
            raise click.ClickException(f"cannot listen on {host}:{port}: {reason}") from None
    return False


def settings_for(database_url: str | None, **overrides):
    """The settings from the environment (and options), validated now: a bad value is a
    one-line error naming its variable, not a traceback or a 500 per request."""
    from server.organic.config import check_filter_settings
    from server.settings import SettingsError, load_settings

    if database_url:
        overrides["database_url"] = database_url
    try:
        settings = load_settings(**{k: v for k, v in overrides.items() if v is not None})
        check_filter_settings(settings.organic)
        return settings
    except SettingsError as exc:
        if database_url and exc.variable == "OIL_DATABASE_URL":  # the option's value: usage
            message = str(exc).replace("invalid setting OIL_DATABASE_URL=", "", 1)
            raise click.BadParameter(message, param_hint="'--database-url'") from None
        raise click.ClickException(str(exc)) from None


def _ping(engine, outcome: list) -> None:
    from sqlalchemy import text

    try:
        with engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        outcome.append(None)
    except BaseException as exc:  # noqa: BLE001 - reported by the caller
        outcome.append(exc)


def wait_for_database(settings) -> None:
    """Connect and ``SELECT 1`` within ``settings.db_start_timeout`` seconds (retrying
    while the database is starting); a clear error otherwise. Each attempt runs in a
    daemon thread and is waited for at most the time left, so a database that accepts
    connections but never answers cannot hold ``oil serve`` at start."""
    import threading
    import time

    from server.db import engine_from_settings

    deadline = time.monotonic() + settings.db_start_timeout
    last = "no answer"
    while True:
        engine = engine_from_settings(settings, immediate=False)
        outcome: list[BaseException | None] = []
        worker = threading.Thread(
            target=_ping, args=(engine, outcome), daemon=True, name="oil-db-wait"
        )
        worker.start()
        worker.join(max(0.5, deadline - time.monotonic()))
        if outcome and outcome[0] is None:
            engine.dispose()
            return
        if outcome:
            exc = outcome[0]
            last = f"{type(exc).__name__}: {(str(exc).splitlines() or [''])[0]}"
            engine.dispose()
        else:
            last = "connected, but no answer (the database does not respond)"
        if time.monotonic() >= deadline:
            raise click.ClickException(
                f"cannot reach the database at {_safe(settings.database_url)} within "
                f"{settings.db_start_timeout:g} s (OIL_DB_START_TIMEOUT): {last}"
            )
        time.sleep(min(0.5, max(0.0, deadline - time.monotonic())))


def migrate_or_fail(target) -> None:
    """Upgrade the database (a URL, or settings: then with their timeouts), turning
    connection errors into a clear CLI error."""
    from sqlalchemy.exc import SQLAlchemyError

    from server.db import SchemaRevisionError, engine_from_settings, make_engine, migrate

    database_url = target if isinstance(target, str) else target.database_url
    engine = None
    try:
        engine = make_engine(target) if isinstance(target, str) else engine_from_settings(target)
        migrate(engine)
    except SchemaRevisionError as exc:  # a newer OIL's database
        raise click.ClickException(
            f"cannot migrate the database at {_safe(database_url)}: {exc}"
        ) from None
    except (SQLAlchemyError, OSError) as exc:  # OSError: an SQLite folder or lock file
        raise click.ClickException(
            f"cannot migrate the database at {_safe(database_url)}: {exc.__class__.__name__}: "
            f"{str(exc).splitlines()[0]}"
        ) from exc
    finally:
        if engine is not None:
            engine.dispose()


def existing_database_or_fail(database_url: str, what: str) -> None:
    """Refuse an SQLite file that does not exist: a command that acts on stored data
    (``what``) would otherwise create an empty database (and its folder) and then find
    nothing; a typo in the path stays visible."""
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError

    try:
        url = make_url(database_url)
    except ArgumentError:
        return  # migrate_or_fail names a malformed URL
    db = url.database
    if url.get_backend_name() != "sqlite" or not db or db == ":memory:" or db.startswith("file:"):
        return
    if not Path(db).expanduser().exists():
        raise click.ClickException(
            f"no database at {Path(db).expanduser()}: nothing {what} "
            "(check --database-url or OIL_DATABASE_URL)"
        )


def refuse_a_memory_database(database_url: str, *, option: bool) -> None:
    """An in-memory SQLite database (``sqlite://``, ``:memory:``, ``mode=memory``) lives
    in one connection: the one ``oil serve`` migrates is gone before the app opens its own
    (empty) ones, and every request failed on a missing table. A usage error instead."""
    from sqlalchemy.engine import make_url

    url = make_url(database_url)
    db = url.database or ""
    memory = db in ("", ":memory:") or "mode=memory" in db or url.query.get("mode") == "memory"
    if url.get_backend_name() != "sqlite" or not memory:
        return
    why = (
        f"{_safe(database_url)!r} is an in-memory SQLite database, which one process's "
        "migration cannot share with the server's connections; use sqlite:///PATH"
    )
    if option:
        raise click.BadParameter(why, param_hint="'--database-url'")
    raise click.ClickException(f"invalid setting OIL_DATABASE_URL: {why}")


def _safe(url: str) -> str:
    from sqlalchemy.engine import make_url

    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001 - only for the message
        return "<invalid URL>"


def _run(settings, *, host: str, port: int, workers: int, log_level: str) -> None:
    import os

    import uvicorn

    from server.http_protocols import http_protocol
    from server.logs import configure_logging, uvicorn_log_config

    configure_logging(settings.log_format, log_level)
    common = {
        "host": host,
        "port": port,
        "log_level": log_level,
        "log_config": uvicorn_log_config(settings.log_format, log_level),
        "access_log": False,  # server/request_log.py logs each request (with its id)
        "timeout_graceful_shutdown": settings.shutdown_timeout,
        "timeout_keep_alive": 5,
        "http": http_protocol(),  # its own 400s as problem documents
    }
    if workers == 1:
        from server.main import create_app

        app = create_app(settings.model_copy(update={"migrate_on_start": False}))
        app.state.exit_after_shutdown = True
        uvicorn.run(app, **common)
        return
    # Workers import the app from the environment: hand them this process's settings.
    os.environ["OIL_DATABASE_URL"] = settings.database_url
    os.environ["OIL_MIGRATE_ON_START"] = "false"  # migrated above, once
    os.environ["OIL_LOG_LEVEL"] = log_level
    uvicorn.run("server.main:worker_app", factory=True, workers=workers, **common)


@click.command()
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to listen on.")
@click.option("--port", default=8000, show_default=True, type=click.IntRange(1, 65535))
@click.option(
    "--workers",
    default=None,
    type=click.IntRange(1, 256),
    help="Worker processes (default: $OIL_WORKERS, else 1).",
)
@click.option(
    "--database-url",
    default=None,
    help="SQLAlchemy URL (default: $OIL_DATABASE_URL, else sqlite:///./oil.db).",
)
@click.option(
    "--log-level",
    default=None,
    type=click.Choice(["critical", "error", "warning", "info", "debug"]),
    help="Log level (default: $OIL_LOG_LEVEL, else info).",
)
def serve(
    host: str, port: int, workers: int | None, database_url: str | None, log_level: str | None
) -> None:
    """Check the settings and the database, migrate, then serve the OIL API (docs at /docs).

    Exits non-zero with a one-line message when a setting is invalid, the port is taken
    or the database cannot be reached within $OIL_DB_START_TIMEOUT seconds.
    """
    settings = settings_for(database_url, workers=workers, log_level=log_level)
    refuse_a_memory_database(settings.database_url, option=bool(database_url))
    if port_in_use(host, port):
        raise click.ClickException(f"port {port} on {host} is already in use; try --port")
    wait_for_database(settings)
    migrate_or_fail(settings)
    click.echo(
        f"OIL serving {_safe(settings.database_url)} at http://{host}:{port} with "
        f"{settings.workers} worker(s) (docs at http://{host}:{port}/docs)",
        err=True,
    )
    _run(settings, host=host, port=port, workers=settings.workers, log_level=settings.log_level)
