"""Bearer tokens: high-entropy random tokens, stored only as their SHA-256 digest.

A token is shown once, when it is made (``oil admin create-token``); the database holds
``sha256(token)`` so a leaked database does not leak usable tokens. Tokens are 256-bit
random, so a plain (unsalted) fast hash is enough: there is nothing to brute-force.
"""

from __future__ import annotations

import hashlib
import secrets
from dataclasses import dataclass

from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session

from server.models import ApiTokenRow, Role, UserRow

TOKEN_PREFIX = "oil_"


def generate_token() -> str:
    """A new clear token: ``oil_`` + 43 url-safe characters (256 random bits)."""
    return TOKEN_PREFIX + secrets.token_urlsafe(32)


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


@dataclass(frozen=True, slots=True)
class IssuedToken:
    user_id: int
    user_name: str
    role: Role
    token: str  #: the clear token: show it once, never store it


#: Longest user name (``users.name`` is ``String(200)``; SQLite would not enforce it).
USER_NAME_LENGTH = 200


def create_token(session: Session, *, name: str, role: Role | str) -> IssuedToken:
    """Issue a token for user ``name`` (created with ``role`` if new) and commit.

    Raises ``ValueError`` if the user exists with another role.
    """
    role = Role(role)
    name = name.strip()
    if not name:
        raise ValueError("user name must not be empty")
    if len(name) > USER_NAME_LENGTH:  # the column's bound; PostgreSQL would refuse it late
        raise ValueError(f"user name must be at most {USER_NAME_LENGTH} characters")
    user = session.scalar(select(UserRow).where(UserRow.name == name))
    if user is None:
        user = UserRow(name=name, role=role.value)
        session.add(user)
        session.flush()
    elif user.role != role.value:
        raise ValueError(f"user {name!r} exists with role {user.role!r}, not {role.value!r}")
    token = generate_token()
    session.add(ApiTokenRow(user_id=user.id, token_hash=hash_token(token)))
    session.commit()
    return IssuedToken(user_id=user.id, user_name=user.name, role=role, token=token)


#: Built once (every request runs it): the user of an active token, by the token's digest.
_Q_TOKEN_USER = (
    select(UserRow)
    .join(ApiTokenRow, ApiTokenRow.user_id == UserRow.id)
    .where(ApiTokenRow.token_hash == bindparam("digest"), ApiTokenRow.revoked.is_(False))
)


def authenticate(session: Session, token: str) -> UserRow | None:
    """The user a clear token belongs to, or None (unknown or revoked)."""
    return session.scalars(_Q_TOKEN_USER, {"digest": hash_token(token)}).first()


def revoke_tokens(session: Session, *, name: str) -> int:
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
    for row in active:
        row.revoked = True
    session.commit()
    return len(active)
