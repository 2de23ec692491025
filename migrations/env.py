"""Alembic environment: the URL comes from the server settings (``OIL_DATABASE_URL``).

An engine handed over by :func:`server.db.migrate` (``config.attributes["engine"]``) is
used as is; otherwise one is made from ``sqlalchemy.url`` if set, else from the settings.
Concurrent upgrades (several server replicas starting at once) are serialised: on
PostgreSQL by an advisory lock, on SQLite by a file lock next to the database.
"""

from __future__ import annotations

from alembic import context
from sqlalchemy import text

from server.db import make_engine, sqlite_migration_lock
from server.models import Base
from server.settings import get_settings

config = context.config
target_metadata = Base.metadata
_LOCK_KEY = 0x011_0001  # arbitrary, constant: "OIL migrations"


def _url() -> str:
    return config.get_main_option("sqlalchemy.url") or get_settings().database_url


def run_migrations_offline() -> None:
    context.configure(
        url=_url(),
        target_metadata=target_metadata,
        literal_binds=True,
        compare_type=True,
        render_as_batch=True,
    )
    with context.begin_transaction():
        context.run_migrations()


def _sqlite_foreign_keys(connection, *, on: bool) -> None:
    """Switch SQLite's foreign-key enforcement on this connection, outside a transaction
    (inside one the pragma is silently ignored). Switching back on, a connection that
    cannot be switched is discarded, so the pool never hands out one without foreign keys
    (ON DELETE SET NULL / CASCADE would silently not run)."""
    if connection.in_transaction():
        connection.commit()
    raw = connection.connection.driver_connection
    raw.execute(f"PRAGMA foreign_keys={'ON' if on else 'OFF'}")
    if on and raw.execute("PRAGMA foreign_keys").fetchone()[0] != 1:
        connection.invalidate()


def run_migrations_online() -> None:
    engine = config.attributes.get("engine")
    owned = engine is None
    if owned:
        engine = make_engine(_url())
    try:
        with sqlite_migration_lock(engine), engine.connect() as connection:
            is_pg = connection.dialect.name == "postgresql"
            if is_pg:
                connection.execute(text("SELECT pg_advisory_lock(:k)"), {"k": _LOCK_KEY})
                connection.commit()
            if not is_pg:
                # Batch mode rebuilds SQLite tables (copy, drop, rename): with foreign keys
                # on, the drop would cascade and delete the rows that reference them
                # (bind_scans of binds, binds of devices). The pragma is a no-op inside a
                # transaction, so it is set on the raw connection before the migration's.
                _sqlite_foreign_keys(connection, on=False)
            try:
                context.configure(
                    connection=connection,
                    target_metadata=target_metadata,
                    compare_type=True,
                    render_as_batch=connection.dialect.name == "sqlite",
                )
                with context.begin_transaction():
                    context.run_migrations()
            finally:
                if is_pg:
                    connection.execute(text("SELECT pg_advisory_unlock(:k)"), {"k": _LOCK_KEY})
                    connection.commit()
                else:
                    _sqlite_foreign_keys(connection, on=True)
    finally:
        if owned:
            engine.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
