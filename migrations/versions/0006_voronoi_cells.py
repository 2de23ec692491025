"""Voronoi cells as rows: ``organic_voronoi_cells`` holds one row per accessible space of a
floor (bound or not, and its cell's site), replacing the JSON document
``organic_floor_state.voronoi``, so a change of a floor's diagram writes only the spaces
whose cell changed instead of re-serialising the whole floor. Stored diagrams are carried
over (upgrade) and back (downgrade).

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-16
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_STATE = sa.table(
    "organic_floor_state", sa.column("floor_id", sa.Integer()), sa.column("voronoi", sa.JSON())
)
_CELLS = sa.table(
    "organic_voronoi_cells",
    sa.column("floor_id", sa.Integer()),
    sa.column("space", sa.String()),
    sa.column("site", sa.String()),
    sa.column("bound", sa.Boolean()),
)


def upgrade() -> None:
    op.create_table(
        "organic_voronoi_cells",
        sa.Column("floor_id", sa.Integer(), nullable=False),
        sa.Column("space", sa.String(length=200), nullable=False),
        sa.Column("site", sa.String(length=200), nullable=True),
        sa.Column("bound", sa.Boolean(), nullable=False),
        sa.ForeignKeyConstraint(
            ["floor_id"],
            ["floors.id"],
            name=op.f("fk_organic_voronoi_cells_floor_id_floors"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("floor_id", "space", name=op.f("pk_organic_voronoi_cells")),
    )
    conn = op.get_bind()
    rows = []
    for floor_id, state in conn.execute(sa.select(_STATE.c.floor_id, _STATE.c.voronoi)):
        state = state or {}
        bound = set(state.get("bound") or ())
        for space, site in (state.get("site") or {}).items():
            rows.append(
                {"floor_id": floor_id, "space": space, "site": site, "bound": space in bound}
            )
    if rows:
        conn.execute(_CELLS.insert(), rows)
    with op.batch_alter_table("organic_floor_state") as batch:
        batch.drop_column("voronoi")


def downgrade() -> None:
    with op.batch_alter_table("organic_floor_state") as batch:
        batch.add_column(sa.Column("voronoi", sa.JSON(), nullable=True))
    conn = op.get_bind()
    states: dict[int, dict] = {}
    for floor_id, space, site, bound in conn.execute(
        sa.select(_CELLS.c.floor_id, _CELLS.c.space, _CELLS.c.site, _CELLS.c.bound)
    ):
        st = states.setdefault(floor_id, {"bound": [], "site": {}})
        st["site"][space] = site
        if bound:
            st["bound"].append(space)
    for floor_id, st in states.items():
        st["bound"].sort()
        conn.execute(_STATE.update().where(_STATE.c.floor_id == floor_id).values(voronoi=st))
    conn.execute(_STATE.update().where(_STATE.c.voronoi.is_(None)).values(voronoi={}))
    with op.batch_alter_table("organic_floor_state") as batch:
        batch.alter_column("voronoi", existing_type=sa.JSON(), nullable=False)
    op.drop_table("organic_voronoi_cells")
