"""A throw-away PostgreSQL database for a benchmark run (the machine's server, trust auth)."""

from __future__ import annotations

import os
from collections.abc import Callable

ADMIN_DSN = "postgresql://postgres@127.0.0.1:5432/test"


def scratch_postgres(prefix: str) -> tuple[str, Callable[[], None]]:
    """Create ``<prefix>_<pid>`` afresh; return its SQLAlchemy URL and a function that drops it."""
    import psycopg

    name = f"{prefix}_{os.getpid()}"
    admin = psycopg.connect(ADMIN_DSN, autocommit=True)
    admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
    admin.execute(f'CREATE DATABASE "{name}"')

    def drop() -> None:
        admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        admin.close()

    return f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}", drop
