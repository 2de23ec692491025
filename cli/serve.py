"""``oil serve``: migrate the database to the newest revision, then serve the API."""

from __future__ import annotations

import socket

import click


def port_in_use(host: str, port: int) -> bool:
    """True if something already listens on ``host:port``."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return True
    return False


def settings_for(database_url: str | None):
    from server.settings import Settings, get_settings

    if database_url:
        return Settings(database_url=database_url)
    return get_settings()


def migrate_or_fail(database_url: str) -> None:
    """Upgrade the database, turning connection errors into a clear CLI error."""
    from sqlalchemy.exc import SQLAlchemyError

    from server.db import migrate

    try:
        migrate(database_url)
    except SQLAlchemyError as exc:
        raise click.ClickException(
            f"cannot migrate the database at {_safe(database_url)}: {exc.__class__.__name__}: "
            f"{str(exc).splitlines()[0]}"
        ) from exc


def _safe(url: str) -> str:
    from sqlalchemy.engine import make_url

    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001 - only for the message
        return "<invalid URL>"


@click.command()
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to listen on.")
@click.option("--port", default=8000, show_default=True, type=click.IntRange(1, 65535))
@click.option(
    "--database-url",
    default=None,
    help="SQLAlchemy URL (default: $OIL_DATABASE_URL, else sqlite:///./oil.db).",
)
@click.option(
    "--log-level",
    default="info",
    show_default=True,
    type=click.Choice(["critical", "error", "warning", "info", "debug"]),
)
def serve(host: str, port: int, database_url: str | None, log_level: str) -> None:
    """Migrate the database, then serve the OIL API (docs at /docs)."""
    import uvicorn

    from server.http_protocols import http_protocol
    from server.main import create_app

    settings = settings_for(database_url)
    if port_in_use(host, port):
        raise click.ClickException(f"port {port} on {host} is already in use; try --port")
    migrate_or_fail(settings.database_url)
    click.echo(
        f"OIL serving {_safe(settings.database_url)} at http://{host}:{port} "
        f"(docs at http://{host}:{port}/docs)",
        err=True,
    )
    uvicorn.run(
        create_app(settings),
        host=host,
        port=port,
        log_level=log_level,
        http=http_protocol(),  # its own 400s as problem documents
    )
