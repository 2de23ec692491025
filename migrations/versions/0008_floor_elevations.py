"""Floors stored with an unusable elevation get the import's fallback.

Before the floor-plan validation refused them (``oil.floorplan.limits.elevation_problem``:
finite metres within ±10 km), an import could store a floor elevation that is NaN (only on
PostgreSQL, whose ``double precision`` keeps NaN; SQLite cannot store one), ±Infinity or
out of range. Such a floor makes every 3-D length through it (vertical route edges)
meaningless, and the plan as stored would no longer pass its own validation. Each such
floor gets ``level`` × 3.5 m — what the import does with an unusable elevation
(``oil.floorplan.thesis_xml.DEFAULT_FLOOR_HEIGHT``). Nothing else changes: re-import the
plans of the affected buildings (logged) to rebuild their route networks.

Downgrade leaves the fixed values (the unusable ones are not worth restoring).

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-17
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

#: As ``oil.floorplan.limits.MAX_ABS_ELEVATION`` and ``thesis_xml.DEFAULT_FLOOR_HEIGHT``
#: at this revision (a migration does not follow later changes of the code).
MAX_ABS_ELEVATION = 10_000.0
FLOOR_HEIGHT = 3.5

log = logging.getLogger("alembic.runtime.migration")


def _unusable() -> str:
    cond = (
        f"elevation IS NULL OR elevation > {MAX_ABS_ELEVATION} OR elevation < -{MAX_ABS_ELEVATION}"
    )
    if op.get_bind().dialect.name == "postgresql":
        cond += " OR elevation = 'NaN'::double precision"  # NaN = NaN holds in PostgreSQL
    return cond


def upgrade() -> None:
    conn = op.get_bind()
    where = _unusable()
    rows = conn.execute(sa.text(f"SELECT DISTINCT building_id FROM floors WHERE {where}")).all()
    if not rows:
        return
    n = conn.execute(
        sa.text(f"UPDATE floors SET elevation = level * {FLOOR_HEIGHT} WHERE {where}")
    ).rowcount
    log.warning(
        "0008: %s floor elevation(s) were unusable and are now level x %s m; re-import the "
        "plans of buildings %s to rebuild their route networks",
        n,
        FLOOR_HEIGHT,
        sorted(r[0] for r in rows),
    )


def downgrade() -> None:
    pass
