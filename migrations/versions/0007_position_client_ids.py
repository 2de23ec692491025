"""Client ids of position reports.

``positions.client_uuid`` (unique, NULL allowed) is the device's own id of a report: a
batch sent again (a retry after a lost response, or the device's outbox after being
offline) is a replay, not a second copy. Reports stored before have no id.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-17
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("positions") as batch:
        batch.add_column(sa.Column("client_uuid", sa.Uuid(), nullable=True))
        batch.create_index("ix_positions_client_uuid", ["client_uuid"], unique=True)


def downgrade() -> None:
    with op.batch_alter_table("positions") as batch:
        batch.drop_index("ix_positions_client_uuid")
        batch.drop_column("client_uuid")
