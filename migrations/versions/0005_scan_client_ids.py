"""Client scan ids, and a scan in at most one bind.

``scans.client_uuid`` (unique, NULL allowed) is the device's own id of a scan: an upload
that repeats it is a replay, not a second scan; ``scans.digest`` (SHA-256 of the scan's
timestamp and readings) tells a replay from an id reused with other content.

``bind_scans.scan_id`` becomes unique: a scan backs at most one bind. Links that broke
this rule before (the same uploaded scans linked by two binds) are resolved here as the
service resolves them now: the earliest bind keeps the scan. Binds that lost a link lose
their stored features (``bind_features``, recomputed from their remaining scans on next
use); run ``oil admin reclassify`` on the affected buildings to rebuild their
fingerprints (docs/server.md).

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-16
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_LATER_LINKS = (
    "FROM bind_scans WHERE EXISTS (SELECT 1 FROM bind_scans AS e"
    " WHERE e.scan_id = bind_scans.scan_id AND e.bind_id < bind_scans.bind_id)"
)


def upgrade() -> None:
    with op.batch_alter_table("scans") as batch:
        batch.add_column(sa.Column("client_uuid", sa.Uuid(), nullable=True))
        batch.add_column(sa.Column("digest", sa.String(length=64), nullable=True))
        batch.create_index("ix_scans_client_uuid", ["client_uuid"], unique=True)
    op.execute(f"DELETE FROM bind_features WHERE bind_id IN (SELECT bind_id {_LATER_LINKS})")
    op.execute(f"DELETE {_LATER_LINKS}")
    with op.batch_alter_table("bind_scans") as batch:
        batch.drop_index("ix_bind_scans_scan_id")
        batch.create_index("ix_bind_scans_scan_id", ["scan_id"], unique=True)


def downgrade() -> None:
    with op.batch_alter_table("bind_scans") as batch:
        batch.drop_index("ix_bind_scans_scan_id")
        batch.create_index("ix_bind_scans_scan_id", ["scan_id"], unique=False)
    with op.batch_alter_table("scans") as batch:
        batch.drop_index("ix_scans_client_uuid")
        batch.drop_column("digest")
        batch.drop_column("client_uuid")
