"""Derived state: bind features, fingerprints (+ AP index), organic versions and
Voronoi coverage per floor, route networks.

Everything here can be dropped and rebuilt from the raw scans, binds and plans
(``oil admin reclassify`` rebuilds fingerprints and coverage; a re-import rebuilds routes).

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_TS = sa.DateTime(timezone=True)


def upgrade() -> None:
    op.create_table(
        "bind_features",
        sa.Column("bind_id", sa.Integer(), nullable=False),
        sa.Column("n_scans", sa.Integer(), nullable=False),
        sa.Column("mean", sa.JSON(), nullable=False),
        sa.Column("counts", sa.JSON(), nullable=False),
        sa.ForeignKeyConstraint(
            ["bind_id"],
            ["binds.id"],
            name=op.f("fk_bind_features_bind_id_binds"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("bind_id", name=op.f("pk_bind_features")),
    )
    op.create_table(
        "organic_building_state",
        sa.Column("building_id", sa.Integer(), nullable=False),
        sa.Column("fingerprint_version", sa.Integer(), nullable=False),
        sa.Column("updated_at", _TS, nullable=False),
        sa.ForeignKeyConstraint(
            ["building_id"],
            ["buildings.id"],
            name=op.f("fk_organic_building_state_building_id_buildings"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("building_id", name=op.f("pk_organic_building_state")),
    )
    op.create_table(
        "organic_floor_state",
        sa.Column("floor_id", sa.Integer(), nullable=False),
        sa.Column("building_id", sa.Integer(), nullable=False),
        sa.Column("fingerprint_version", sa.Integer(), nullable=False),
        sa.Column("coverage_version", sa.Integer(), nullable=False),
        sa.Column("voronoi", sa.JSON(), nullable=False),
        sa.Column("updated_at", _TS, nullable=False),
        sa.ForeignKeyConstraint(
            ["building_id"],
            ["buildings.id"],
            name=op.f("fk_organic_floor_state_building_id_buildings"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["floor_id"],
            ["floors.id"],
            name=op.f("fk_organic_floor_state_floor_id_floors"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("floor_id", name=op.f("pk_organic_floor_state")),
    )
    op.create_index(
        op.f("ix_organic_floor_state_building_id"), "organic_floor_state", ["building_id"]
    )
    op.create_table(
        "space_fingerprints",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("building_id", sa.Integer(), nullable=False),
        sa.Column("space_name", sa.String(length=200), nullable=False),
        sa.Column("space_id", sa.Integer(), nullable=True),
        sa.Column("floor_id", sa.Integer(), nullable=True),
        sa.Column("floor_name", sa.String(length=200), nullable=True),
        sa.Column("version", sa.Integer(), nullable=False),
        sa.Column("removed", sa.Boolean(), nullable=False),
        sa.Column("n_scans", sa.Integer(), nullable=False),
        sa.Column("n_binds", sa.Integer(), nullable=False),
        sa.Column("centroid_x", sa.Float(), nullable=True),
        sa.Column("centroid_y", sa.Float(), nullable=True),
        sa.Column("aps", sa.JSON(), nullable=False),
        sa.Column("updated_at", _TS, nullable=False),
        sa.ForeignKeyConstraint(
            ["building_id"],
            ["buildings.id"],
            name=op.f("fk_space_fingerprints_building_id_buildings"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["floor_id"],
            ["floors.id"],
            name=op.f("fk_space_fingerprints_floor_id_floors"),
            ondelete="SET NULL",
        ),
        sa.ForeignKeyConstraint(
            ["space_id"],
            ["spaces.id"],
            name=op.f("fk_space_fingerprints_space_id_spaces"),
            ondelete="SET NULL",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_space_fingerprints")),
        sa.UniqueConstraint(
            "building_id", "space_name", name=op.f("uq_space_fingerprints_building_id_space_name")
        ),
    )
    op.create_index(
        "ix_space_fingerprints_building_id_version",
        "space_fingerprints",
        ["building_id", "version"],
    )
    op.create_index(op.f("ix_space_fingerprints_floor_id"), "space_fingerprints", ["floor_id"])
    op.create_index(op.f("ix_space_fingerprints_space_id"), "space_fingerprints", ["space_id"])
    op.create_table(
        "fingerprint_aps",
        sa.Column("fingerprint_id", sa.Integer(), nullable=False),
        sa.Column("bssid", sa.String(length=17), nullable=False),
        sa.ForeignKeyConstraint(
            ["fingerprint_id"],
            ["space_fingerprints.id"],
            name=op.f("fk_fingerprint_aps_fingerprint_id_space_fingerprints"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("fingerprint_id", "bssid", name=op.f("pk_fingerprint_aps")),
    )
    op.create_index(op.f("ix_fingerprint_aps_bssid"), "fingerprint_aps", ["bssid"])
    op.create_table(
        "route_networks",
        sa.Column("building_id", sa.Integer(), nullable=False),
        sa.Column("plan_version", sa.Integer(), nullable=False),
        sa.Column("geojson", sa.JSON(), nullable=False),
        sa.Column("summary", sa.JSON(), nullable=False),
        sa.Column("build_s", sa.Float(), nullable=False),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("created_at", _TS, nullable=False),
        sa.ForeignKeyConstraint(
            ["building_id"],
            ["buildings.id"],
            name=op.f("fk_route_networks_building_id_buildings"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("building_id", name=op.f("pk_route_networks")),
    )


def downgrade() -> None:
    op.drop_table("route_networks")
    op.drop_index(op.f("ix_fingerprint_aps_bssid"), table_name="fingerprint_aps")
    op.drop_table("fingerprint_aps")
    op.drop_index(op.f("ix_space_fingerprints_space_id"), table_name="space_fingerprints")
    op.drop_index(op.f("ix_space_fingerprints_floor_id"), table_name="space_fingerprints")
    op.drop_index("ix_space_fingerprints_building_id_version", table_name="space_fingerprints")
    op.drop_table("space_fingerprints")
    op.drop_index(op.f("ix_organic_floor_state_building_id"), table_name="organic_floor_state")
    op.drop_table("organic_floor_state")
    op.drop_table("organic_building_state")
    op.drop_table("bind_features")
