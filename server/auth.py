"""Bearer tokens: high-entropy random tokens, stored only as their SHA-256 digest.

A token is shown once, when it is made (``oil admin create-token``); the database holds
``sha256(token)`` so a leaked database does not leak usable tokens. Tokens are 256-bit
random, so a plain (unsalted) fast hash is enough: there is nothing to brute-force.

A token made since revision 0011 reads ``oil_<token_id>_<secret>``: ``token_id`` is its
public name (8 characters of ``[a-z0-9]``, stored in clear, shown by ``oil admin
list-tokens``, given to ``oil admin revoke-token``) and ``secret`` the 256 random bits;
the id adds nothing to, and takes nothing from, the secret. Tokens made before keep
their form and a random id of their own.

A token may expire (``expires_at``; None: never). A lookup (:func:`check_token`) tells an
expired token apart from one that is unknown or revoked — a distinction only the holder
of a real token's whole secret can see — but never an unknown token from a revoked one.
``last_used_at`` is recorded at most once per ``touch_seconds`` per token (a conditional
UPDATE, :func:`touch_token`), not on every request.
"""

from __future__ import annotations

import hashlib
import secrets
import string
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Literal

from sqlalchemy import Update, bindparam, or_, select, update
from sqlalchemy.orm import Session

from server.model_base import utcnow
from server.models import ApiTokenRow, Role, UserRow

TOKEN_PREFIX = "oil_"
TOKEN_ID_ALPHABET = string.ascii_lowercase + string.digits
TOKEN_ID_LENGTH = 8
#: Longest label (``api_tokens.label`` is ``String(200)``).
LABEL_LENGTH = 200


def new_token_id() -> str:
    """A random public token id: 8 characters of ``[a-z0-9]`` (~41 bits)."""
    return "".join(secrets.choice(TOKEN_ID_ALPHABET) for _ in range(TOKEN_ID_LENGTH))


def generate_token(token_id: str | None = None) -> str:
    """A new clear token: ``oil_<token_id>_`` + 43 url-safe characters (256 random bits)."""
    return f"{TOKEN_PREFIX}{token_id or new_token_id()}_{secrets.token_urlsafe(32)}"


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


@dataclass(frozen=True, slots=True)
class IssuedToken:
    user_id: int
    user_name: str
    role: Role
    token: str  #: the clear token: show it once, never store it
    token_id: str = ""  #: its public name
    expires_at: datetime | None = None  #: None: never
    label: str | None = None


#: Longest user name (``users.name`` is ``String(200)``; SQLite would not enforce it).
USER_NAME_LENGTH = 200


def _checked_label(label: str | None) -> str | None:
    if label is None:
        return None
    label = label.strip()
    if len(label) > LABEL_LENGTH:
        raise ValueError(f"label must be at most {LABEL_LENGTH} characters")
    if not label.isprintable():
        raise ValueError("label must be printable text (no control characters)")
    return label or None


def create_token(
    session: Session,
    *,
    name: str,
    role: Role | str,
    expires_in: timedelta | None = None,
    label: str | None = None,
    now: datetime | None = None,
) -> IssuedToken:
    """Issue a token for user ``name`` (created with ``role`` if new) and commit.

    ``expires_in``: its lifetime from ``now`` (None: it never expires); ``label``: a note
    for admins (e.g. ``"ward 7 tablets"``). Raises ``ValueError`` if the user exists with
    another role, or for an empty or over-long name or label, or a lifetime that is not
    positive.
    """
    role = Role(role)
    name = name.strip()
    if not name:
        raise ValueError("user name must not be empty")
    if len(name) > USER_NAME_LENGTH:  # the column's bound; PostgreSQL would refuse it late
        raise ValueError(f"user name must be at most {USER_NAME_LENGTH} characters")
    label = _checked_label(label)
    if expires_in is not None and expires_in <= timedelta(0):
        raise ValueError("a token's lifetime must be positive (None: it never expires)")
    now = now or utcnow()
    user = session.scalar(select(UserRow).where(UserRow.name == name))
    if user is None:
        user = UserRow(name=name, role=role.value)
        session.add(user)
        session.flush()
    elif user.role != role.value:
        raise ValueError(f"user {name!r} exists with role {user.role!r}, not {role.value!r}")
    token_id = new_token_id()
    while session.scalar(select(ApiTokenRow.id).where(ApiTokenRow.token_id == token_id)):
        token_id = new_token_id()  # one chance in ~2.8e12 per stored token
    token = generate_token(token_id)
    expires_at = now + expires_in if expires_in is not None else None
    row = ApiTokenRow(
        user_id=user.id,
        token_hash=hash_token(token),
        token_id=token_id,
        label=label,
        created_at=now,
        expires_at=expires_at,
    )
    session.add(row)
    session.commit()
    return IssuedToken(
        user_id=user.id,
        user_name=user.name,
        role=role,
        token=token,
        token_id=token_id,
        expires_at=expires_at,
        label=label,
    )


#: Built once (every request runs it): the user of a token that is not revoked, with the
#: token's key, expiry and last use, by the token's digest.
_Q_TOKEN_USER = (
    select(UserRow, ApiTokenRow.id, ApiTokenRow.expires_at, ApiTokenRow.last_used_at)
    .join(ApiTokenRow, ApiTokenRow.user_id == UserRow.id)
    .where(ApiTokenRow.token_hash == bindparam("digest"), ApiTokenRow.revoked.is_(False))
)


@dataclass(frozen=True, slots=True)
class TokenCheck:
    """What a token lookup found.

    ``status``: ``"ok"``, ``"invalid"`` (unknown or revoked: one answer, so a caller
    cannot learn which) or ``"expired"``. ``user``: the token's user when ``"ok"``.
    ``touch_due``: its last use was recorded ``touch_seconds`` ago or more (or never):
    :func:`touch_token` it.
    """

    status: Literal["ok", "invalid", "expired"]
    user: UserRow | None = None
    token_pk: int | None = None
    touch_due: bool = False
    now: datetime | None = None


_INVALID = TokenCheck("invalid")


def check_token(
    session: Session,
    token: str,
    *,
    now: datetime | None = None,
    touch_seconds: float = 300.0,
) -> TokenCheck:
    """Look a clear token up: one indexed read, no write (see :class:`TokenCheck`)."""
    row = session.execute(_Q_TOKEN_USER, {"digest": hash_token(token)}).first()
    if row is None:
        return _INVALID
    user, pk, expires_at, last_used_at = row
    now = now or utcnow()
    if expires_at is not None and expires_at <= now:
        return TokenCheck("expired", token_pk=pk, now=now)
    due = last_used_at is None or (now - last_used_at).total_seconds() >= touch_seconds
    return TokenCheck("ok", user=user, token_pk=pk, touch_due=due, now=now)


def authenticate(session: Session, token: str, *, now: datetime | None = None) -> UserRow | None:
    """The user a clear token belongs to, or None (unknown, revoked or expired)."""
    return check_token(session, token, now=now).user


def touch_statement(pk: int, now: datetime, touch_seconds: float) -> Update:
    """``last_used_at = now`` for token ``pk`` unless another request recorded a use within
    ``touch_seconds`` (so replicas racing on one token write it once)."""
    since = now - timedelta(seconds=touch_seconds)
    return (
        update(ApiTokenRow)
        .where(
            ApiTokenRow.id == pk,
            or_(ApiTokenRow.last_used_at.is_(None), ApiTokenRow.last_used_at <= since),
        )
        .values(last_used_at=now)
        .execution_options(synchronize_session=False)
    )


def touch_token(session: Session, check: TokenCheck, *, touch_seconds: float = 300.0) -> bool:
    """Record a successful lookup's use in ``session`` (no commit); True if a row changed."""
    if check.status != "ok" or check.token_pk is None or check.now is None:
        return False
    result = session.execute(touch_statement(check.token_pk, check.now, touch_seconds))
    return bool(getattr(result, "rowcount", 0))


# --------------------------------------------------------------------------- admin


@dataclass(frozen=True, slots=True)
class TokenInfo:
    """A token as an admin sees it: everything but its secret (and its hash)."""

    token_id: str
    user_name: str
    role: str
    label: str | None
    created_at: datetime
    expires_at: datetime | None
    last_used_at: datetime | None
    revoked: bool
    revoked_at: datetime | None

    def state(self, now: datetime) -> Literal["active", "expired", "revoked"]:
        if self.revoked:
            return "revoked"
        if self.expires_at is not None and self.expires_at <= now:
            return "expired"
        return "active"


def _info(row: ApiTokenRow, user: UserRow) -> TokenInfo:
    return TokenInfo(
        token_id=row.token_id,
        user_name=user.name,
        role=user.role,
        label=row.label,
        created_at=row.created_at,
        expires_at=row.expires_at,
        last_used_at=row.last_used_at,
        revoked=row.revoked,
        revoked_at=row.revoked_at,
    )


def list_tokens(session: Session, *, name: str | None = None) -> list[TokenInfo]:
    """Every token (of user ``name``), by user name then creation. ``KeyError`` if there
    is no user ``name``."""
    q = select(ApiTokenRow, UserRow).join(UserRow, ApiTokenRow.user_id == UserRow.id)
    if name is not None:
        if session.scalar(select(UserRow.id).where(UserRow.name == name)) is None:
            raise KeyError(name)
        q = q.where(UserRow.name == name)
    q = q.order_by(UserRow.name, ApiTokenRow.created_at, ApiTokenRow.id)
    return [_info(row, user) for row, user in session.execute(q)]


def revoke_token(
    session: Session, *, token_id: str, now: datetime | None = None
) -> tuple[TokenInfo, bool]:
    """Revoke the token named ``token_id`` and commit; (the token as now stored, whether it
    was active before). Revoking a revoked token changes nothing. ``KeyError`` if there is
    no such token."""
    found = session.execute(
        select(ApiTokenRow, UserRow)
        .join(UserRow, ApiTokenRow.user_id == UserRow.id)
        .where(ApiTokenRow.token_id == token_id.strip().lower())
    ).first()
    if found is None:
        raise KeyError(token_id)
    row, user = found
    was_active = not row.revoked
    if was_active:
        row.revoked = True
        row.revoked_at = now or utcnow()
        session.commit()
    return _info(row, user), was_active


def revoke_tokens(session: Session, *, name: str, now: datetime | None = None) -> int:
    """Revoke every token of user ``name`` and commit; how many were active.

    Raises ``KeyError`` if there is no such user.
    """
    user = session.scalar(select(UserRow).where(UserRow.name == name))
    if user is None:
        raise KeyError(name)
    active = list(
        session.scalars(
            select(ApiTokenRow).where(
                ApiTokenRow.user_id == user.id, ApiTokenRow.revoked.is_(False)
            )
        )
    )
    now = now or utcnow()
    for row in active:
        row.revoked = True
        row.revoked_at = now
    session.commit()
    return len(active)
