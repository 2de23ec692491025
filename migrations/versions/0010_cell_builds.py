"""Cell fingerprints built after commit: the compact wire form and the build claim.

``cell_fingerprints`` gains ``doc_compact_gz`` (wire form 2 of
``oil.fingerprint.cells.CellFingerprints``, gzip-compressed JSON, built with ``doc_gz``)
and the claim of a background build (``build_owner``, ``build_until``: one builder at a
time per floor across processes, taken by a conditional UPDATE; an expired claim is a
crashed builder's and may be taken over). The floor's "dirty" mark needs no column: it is
``survey_version`` (bumped in every survey's transaction) or the building's plan version
differing from what the stored document was built from; the upgrade sets it on every
floor built before, so form 2 gets built. Derived columns only: dropping them loses
nothing.

Revision ID: 0010
Revises: 0009
Create Date: 2026-12-17
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0010"
down_revision: str | None = "0009"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("cell_fingerprints") as batch:
        batch.add_column(sa.Column("doc_compact_gz", sa.LargeBinary(), nullable=True))
        batch.add_column(sa.Column("build_owner", sa.String(length=200), nullable=True))
        batch.add_column(sa.Column("build_until", sa.DateTime(timezone=True), nullable=True))
    # Documents built before form 2 are marked stale, so the builder adds form 2 to them
    # (reads keep serving the stored form 1 meanwhile).
    op.execute("UPDATE cell_fingerprints SET built_survey_version = NULL")


def downgrade() -> None:
    with op.batch_alter_table("cell_fingerprints") as batch:
        batch.drop_column("build_until")
        batch.drop_column("build_owner")
        batch.drop_column("doc_compact_gz")
