"""Survey walks (positioned binds) and per-floor cell fingerprints (issue 13 §3).

``surveys``: a walk over one floor with its timed path (``waypoints``: ``[[t, x, y], ...]``,
``t`` seconds after ``start_time``), idempotent on ``client_uuid`` (``digest``: the
request's content, telling a replay from a reused id). Its scans are ordinary raw scans of
the device, linked by ``survey_scans`` (a scan belongs to at most one survey) with the ages
of their readings (``seen``: ``{bssid: seconds before the scan}``, when the device gave
them). Raw data: never rebuilt.

``cell_fingerprints``: derived, one row per floor: ``survey_version`` counts the floor's
surveys (bumped by every upload, in its transaction); ``doc_gz`` is the floor's
``CellFingerprints`` wire form (gzip-compressed JSON: served as it is stored) built from
``built_survey_version`` surveys on plan ``built_plan_version``, stamped ``version``
(bumped by every rebuild). Dropping its rows loses nothing: the next read rebuilds them.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-17
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009"
down_revision: str | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "surveys",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("client_uuid", sa.Uuid(), nullable=False),
        sa.Column("user_id", sa.Integer(), nullable=False),
        sa.Column("device_id", sa.Integer(), nullable=False),
        sa.Column("building_id", sa.Integer(), nullable=False),
        sa.Column("floor_id", sa.Integer(), nullable=True),
        sa.Column("floor_name", sa.String(200), nullable=False),
        sa.Column("start_time", sa.DateTime(timezone=True), nullable=False),
        sa.Column("end_time", sa.DateTime(timezone=True), nullable=False),
        sa.Column("waypoints", sa.JSON(), nullable=False),
        sa.Column("n_scans", sa.Integer(), nullable=False),
        sa.Column("digest", sa.String(64), nullable=False),
        sa.Column("received_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint("end_time >= start_time", name=op.f("ck_surveys_interval")),
        sa.ForeignKeyConstraint(
            ["user_id"], ["users.id"], name=op.f("fk_surveys_user_id_users"), ondelete="CASCADE"
        ),
        sa.ForeignKeyConstraint(
            ["device_id"],
            ["devices.id"],
            name=op.f("fk_surveys_device_id_devices"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["building_id"],
            ["buildings.id"],
            name=op.f("fk_surveys_building_id_buildings"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["floor_id"],
            ["floors.id"],
            name=op.f("fk_surveys_floor_id_floors"),
            ondelete="SET NULL",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_surveys")),
        sa.UniqueConstraint("client_uuid", name=op.f("uq_surveys_client_uuid")),
    )
    op.create_index("ix_surveys_user_id", "surveys", ["user_id"])
    op.create_index("ix_surveys_floor_id", "surveys", ["floor_id"])
    op.create_index("ix_surveys_building_id_floor_name", "surveys", ["building_id", "floor_name"])
    op.create_table(
        "survey_scans",
        sa.Column("survey_id", sa.Integer(), nullable=False),
        sa.Column("scan_id", sa.Integer(), nullable=False),
        sa.Column("seen", sa.JSON(), nullable=True),
        sa.ForeignKeyConstraint(
            ["survey_id"],
            ["surveys.id"],
            name=op.f("fk_survey_scans_survey_id_surveys"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["scan_id"],
            ["scans.id"],
            name=op.f("fk_survey_scans_scan_id_scans"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("survey_id", "scan_id", name=op.f("pk_survey_scans")),
    )
    op.create_index("ix_survey_scans_scan_id", "survey_scans", ["scan_id"], unique=True)
    op.create_table(
        "cell_fingerprints",
        sa.Column("floor_id", sa.Integer(), nullable=False),
        sa.Column("building_id", sa.Integer(), nullable=False),
        sa.Column("survey_version", sa.Integer(), nullable=False),
        sa.Column("version", sa.Integer(), nullable=False),
        sa.Column("built_survey_version", sa.Integer(), nullable=True),
        sa.Column("built_plan_version", sa.Integer(), nullable=True),
        sa.Column("doc_gz", sa.LargeBinary(), nullable=True),
        sa.Column("summary", sa.JSON(), nullable=False),
        sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["floor_id"],
            ["floors.id"],
            name=op.f("fk_cell_fingerprints_floor_id_floors"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["building_id"],
            ["buildings.id"],
            name=op.f("fk_cell_fingerprints_building_id_buildings"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("floor_id", name=op.f("pk_cell_fingerprints")),
    )
    op.create_index("ix_cell_fingerprints_building_id", "cell_fingerprints", ["building_id"])


def downgrade() -> None:
    op.drop_index("ix_cell_fingerprints_building_id", table_name="cell_fingerprints")
    op.drop_table("cell_fingerprints")
    op.drop_index("ix_survey_scans_scan_id", table_name="survey_scans")
    op.drop_table("survey_scans")
    op.drop_index("ix_surveys_building_id_floor_name", table_name="surveys")
    op.drop_index("ix_surveys_floor_id", table_name="surveys")
    op.drop_index("ix_surveys_user_id", table_name="surveys")
    op.drop_table("surveys")
