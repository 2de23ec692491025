"""The web map's state: bind overrides, position consent per device, positions.

``binds.override`` holds an administrator's decision (``accept``/``reject``; NULL: the
filter decides), which the filter never changes. ``devices.positions_consent`` is the
owner's opt-in to storing the device's position reports, kept in ``positions`` (personal
data, purged after ``OIL_POSITION_RETENTION_HOURS``).

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-16
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("binds") as batch:
        batch.add_column(sa.Column("override", sa.String(length=8), nullable=True))
        batch.create_check_constraint(
            op.f("ck_binds_override"), "override IS NULL OR override IN ('accept', 'reject')"
        )
    with op.batch_alter_table("devices") as batch:
        batch.add_column(
            sa.Column("positions_consent", sa.Boolean(), nullable=False, server_default=sa.false())
        )
    op.create_table(
        "positions",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("device_id", sa.Integer(), nullable=False),
        sa.Column("building_id", sa.Integer(), nullable=False),
        sa.Column("floor_id", sa.Integer(), nullable=False),
        sa.Column("space_name", sa.String(length=200), nullable=True),
        sa.Column("x", sa.Float(), nullable=False),
        sa.Column("y", sa.Float(), nullable=False),
        sa.Column("probability", sa.Float(), nullable=True),
        sa.Column("uncertainty_m", sa.Float(), nullable=True),
        sa.Column("time", sa.DateTime(timezone=True), nullable=False),
        sa.Column("source", sa.String(length=16), nullable=False),
        sa.Column("received_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint("source IN ('wifi', 'matched')", name=op.f("ck_positions_source")),
        sa.ForeignKeyConstraint(
            ["building_id"],
            ["buildings.id"],
            name=op.f("fk_positions_building_id_buildings"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["device_id"],
            ["devices.id"],
            name=op.f("fk_positions_device_id_devices"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["floor_id"],
            ["floors.id"],
            name=op.f("fk_positions_floor_id_floors"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_positions")),
    )
    op.create_index("ix_positions_device_id_time", "positions", ["device_id", "time"])
    op.create_index(
        "ix_positions_floor_id_device_id_time", "positions", ["floor_id", "device_id", "time"]
    )
    op.create_index("ix_positions_time", "positions", ["time"])


def downgrade() -> None:
    op.drop_index("ix_positions_time", table_name="positions")
    op.drop_index("ix_positions_floor_id_device_id_time", table_name="positions")
    op.drop_index("ix_positions_device_id_time", table_name="positions")
    op.drop_table("positions")
    with op.batch_alter_table("devices") as batch:
        batch.drop_column("positions_consent")
    with op.batch_alter_table("binds") as batch:
        batch.drop_constraint(op.f("ck_binds_override"), type_="check")
        batch.drop_column("override")
