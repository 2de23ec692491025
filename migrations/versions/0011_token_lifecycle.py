"""API tokens that expire, are named and are revoked one at a time.

``api_tokens`` gains ``token_id`` (a public name: 8 random characters of ``[a-z0-9]``,
unique; tokens made from now on carry it in clear, ``oil_<token_id>_<secret>``), an
optional ``label``, ``expires_at`` (NULL: never, as every token made before), and
``last_used_at`` / ``revoked_at`` (NULL: not known). Existing tokens keep working: their
hash is unchanged, they never expire, and each gets a random ``token_id`` here (not
derivable from the token, which is not stored; ``oil admin list-tokens`` shows them).
The downgrade drops the columns (the expiry of tokens made meanwhile with one is lost:
they then never expire).

Revision ID: 0011
Revises: 0010
Create Date: 2026-12-17
"""

from __future__ import annotations

import secrets
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0011"
down_revision: str | None = "0010"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

#: As server.auth.TOKEN_ID_ALPHABET / TOKEN_ID_LENGTH (copied: a migration is frozen).
_ALPHABET = "abcdefghijklmnopqrstuvwxyz0123456789"
_LENGTH = 8


def _new_ids(n: int) -> list[str]:
    ids: set[str] = set()
    while len(ids) < n:
        ids.add("".join(secrets.choice(_ALPHABET) for _ in range(_LENGTH)))
    return sorted(ids)


def upgrade() -> None:
    with op.batch_alter_table("api_tokens") as batch:
        batch.add_column(sa.Column("token_id", sa.String(length=16), nullable=True))
        batch.add_column(sa.Column("label", sa.String(length=200), nullable=True))
        batch.add_column(sa.Column("expires_at", sa.DateTime(timezone=True), nullable=True))
        batch.add_column(sa.Column("last_used_at", sa.DateTime(timezone=True), nullable=True))
        batch.add_column(sa.Column("revoked_at", sa.DateTime(timezone=True), nullable=True))
    conn = op.get_bind()
    pks = conn.execute(sa.text("SELECT id FROM api_tokens ORDER BY id")).scalars().all()
    if pks:
        conn.execute(
            sa.text("UPDATE api_tokens SET token_id = :tid WHERE id = :pk"),
            [{"tid": tid, "pk": pk} for pk, tid in zip(pks, _new_ids(len(pks)), strict=True)],
        )
    with op.batch_alter_table("api_tokens") as batch:
        batch.alter_column("token_id", existing_type=sa.String(length=16), nullable=False)
        batch.create_unique_constraint(batch.f("uq_api_tokens_token_id"), ["token_id"])


def downgrade() -> None:
    with op.batch_alter_table("api_tokens") as batch:
        batch.drop_constraint(batch.f("uq_api_tokens_token_id"), type_="unique")
        batch.drop_column("revoked_at")
        batch.drop_column("last_used_at")
        batch.drop_column("expires_at")
        batch.drop_column("label")
        batch.drop_column("token_id")
