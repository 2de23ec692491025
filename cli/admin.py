"""``oil admin``: administration of a server's database (tokens; more commands later)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime, timedelta
from typing import TYPE_CHECKING

import click

from cli.admin_organic import reclassify as _reclassify
from cli.serve import existing_database_or_fail, migrate_or_fail, settings_for

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

    from server.auth import TokenInfo


@click.group()
def admin() -> None:
    """Administration: API tokens (acts directly on the database)."""


_DB_HELP = "SQLAlchemy URL (default: $OIL_DATABASE_URL, else sqlite:///./oil.db)."


@contextmanager
def _token_session(database_url: str, *, existing: str | None = None) -> Iterator[Session]:
    """A session on the migrated database, its engine disposed after. ``existing``: the
    verb of a command that needs a database already there (a missing SQLite file fails
    with it instead of being made empty)."""
    from server.db import make_engine, make_sessionmaker

    if existing is not None:
        existing_database_or_fail(database_url, existing)
    migrate_or_fail(database_url)
    engine = make_engine(database_url)
    try:
        with make_sessionmaker(engine)() as session:
            yield session
    finally:
        engine.dispose()


def _expires_in(raw: str | None, default: timedelta | None) -> timedelta | None:
    """``--expires-in`` (a duration, or ``never``), else the server's ``OIL_TOKEN_TTL``."""
    from server.settings import parse_duration

    if raw is None:
        return default
    try:
        return parse_duration(raw)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="'--expires-in'") from None


def _iso(t: datetime | None) -> str | None:
    return (
        None
        if t is None
        else t.astimezone(UTC).isoformat(timespec="seconds").replace("+00:00", "Z")
    )


@admin.command("create-token")
@click.option("--role", type=click.Choice(["admin", "user"]), required=True)
@click.option("--name", required=True, help="User name (created if new).")
@click.option(
    "--expires-in",
    default=None,
    metavar="DURATION",
    help="Lifetime: a whole number and s, m, h or d (90d, 12h); 'never': no expiry "
    "(default: $OIL_TOKEN_TTL, else never).",
)
@click.option("--label", default=None, help="A note shown by list-tokens (e.g. 'ward 7 tablets').")
@click.option("--database-url", default=None, help=_DB_HELP)
def create_token_cmd(
    role: str, name: str, expires_in: str | None, label: str | None, database_url: str | None
) -> None:
    """Create an API token and print it (shown once; only its hash is stored)."""
    from server.auth import create_token

    settings = settings_for(database_url)
    lifetime = _expires_in(expires_in, settings.token_ttl)
    try:
        with _token_session(settings.database_url) as session:
            issued = create_token(session, name=name, role=role, expires_in=lifetime, label=label)
    except ValueError as exc:
        raise click.ClickException(str(exc)) from exc
    until = f"expires {_iso(issued.expires_at)}" if issued.expires_at else "never expires"
    click.echo(
        f"created {role} token {issued.token_id} for {name!r} ({until}; store it now: it is "
        "shown only once)",
        err=True,
    )
    click.echo(issued.token)


_COLUMNS = ("id", "user", "role", "state", "created", "expires", "last used", "label")


def _token_record(info: TokenInfo, now: datetime) -> dict[str, object]:
    return {
        "id": info.token_id,
        "user": info.user_name,
        "role": info.role,
        "state": info.state(now),
        "created_at": _iso(info.created_at),
        "expires_at": _iso(info.expires_at),
        "last_used_at": _iso(info.last_used_at),
        "revoked_at": _iso(info.revoked_at),
        "label": info.label,
    }


def _table(records: list[dict[str, object]]) -> str:
    keys = ("id", "user", "role", "state", "created_at", "expires_at", "last_used_at", "label")
    rows = [_COLUMNS] + [tuple("-" if r[k] is None else str(r[k]) for k in keys) for r in records]
    widths = [max(len(row[i]) for row in rows) for i in range(len(_COLUMNS))]
    return "\n".join(
        "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
        for row in rows
    )


@admin.command("list-tokens")
@click.option("--name", default=None, help="Only this user's tokens.")
@click.option("--json", "as_json", is_flag=True, help="One JSON array (times in ISO 8601 UTC).")
@click.option("--database-url", default=None, help=_DB_HELP)
def list_tokens_cmd(name: str | None, as_json: bool, database_url: str | None) -> None:
    """List API tokens: id, user, role, state, created, expires, last used, label (never
    a secret). State: active, expired or revoked; 'last used' is recorded at most once
    per $OIL_TOKEN_TOUCH_SECONDS (default 300 s)."""
    from server.auth import list_tokens
    from server.model_base import utcnow

    try:
        with _token_session(settings_for(database_url).database_url, existing="to list") as s:
            infos = list_tokens(s, name=name)
    except KeyError:
        raise click.ClickException(f"no user {name!r}") from None
    now = utcnow()
    records = [_token_record(i, now) for i in infos]
    if as_json:
        click.echo(json.dumps(records, indent=2))
    elif records:
        click.echo(_table(records))
    else:
        click.echo("no tokens" + (f" of {name!r}" if name else ""), err=True)


@admin.command("revoke-token")
@click.argument("token_id", metavar="ID")
@click.option("--database-url", default=None, help=_DB_HELP)
def revoke_token_cmd(token_id: str, database_url: str | None) -> None:
    """Revoke one API token by its id (see list-tokens); it answers 401 from now on."""
    from server.auth import revoke_token

    if token_id.startswith("oil_"):
        raise click.BadParameter(
            "give the token's id (list-tokens; for a token made since 0011, the 8 "
            "characters after 'oil_'), not the token itself",
            param_hint="'ID'",
        )
    try:
        with _token_session(settings_for(database_url).database_url, existing="to revoke") as s:
            info, was_active = revoke_token(s, token_id=token_id)
    except KeyError:
        raise click.ClickException(f"no token with id {token_id!r} (see list-tokens)") from None
    if was_active:
        click.echo(f"revoked token {info.token_id} of {info.user_name!r}")
    else:
        click.echo(f"token {info.token_id} of {info.user_name!r} was revoked already")


@admin.command("revoke-tokens")
@click.option("--name", required=True, help="User whose tokens are revoked.")
@click.option(
    "--database-url",
    default=None,
    help=_DB_HELP,
)
def revoke_tokens_cmd(name: str, database_url: str | None) -> None:
    """Revoke every API token of a user (they answer 401 from now on)."""
    from server.auth import revoke_tokens

    try:
        with _token_session(settings_for(database_url).database_url, existing="to revoke") as s:
            n = revoke_tokens(s, name=name)
    except KeyError:
        raise click.ClickException(f"no user {name!r}") from None
    click.echo(f"revoked {n} token(s) of {name!r}")


# Re-run the erroneous-bind filter over a building (its own module: it needs the server's
# organic pipeline).
admin.add_command(_reclassify)
