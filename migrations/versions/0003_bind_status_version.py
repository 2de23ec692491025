"""Bind status versions: ``binds.status_version`` is the building fingerprint version of
the transaction that last changed the bind's status (or made it accepted), so a worker's
in-process cache of a building's accepted binds catches up with one indexed delta query
(``status_version > cached version``) instead of re-reading them per bind
(server/services/organic.py, "Accepted-bind cache"). NULL: never part of an accepted-set
change (e.g. stored before this revision; a cache then loads the building in full).

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-13
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("binds") as batch:
        batch.add_column(sa.Column("status_version", sa.Integer(), nullable=True))
    op.create_index(
        "ix_binds_building_id_status_version", "binds", ["building_id", "status_version"]
    )


def downgrade() -> None:
    op.drop_index("ix_binds_building_id_status_version", table_name="binds")
    with op.batch_alter_table("binds") as batch:
        batch.drop_column("status_version")
