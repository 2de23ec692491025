"""Serving fingerprints: versioned wire documents and the nearby look-up.

:func:`fingerprint_document` serves the :mod:`oil.fingerprint.wire` ``counts`` format
(a full snapshot for ``since=0``, else the spaces changed after ``since`` plus removals),
so a client merges it with :func:`oil.fingerprint.wire.merge_wire` as is.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from oil.fingerprint.counts import GRID
from oil.fingerprint.wire import FORMAT, FORMAT_VERSION
from server.models import (
    BuildingRow,
    FingerprintApRow,
    FloorRow,
    OrganicBuildingStateRow,
    OrganicFloorStateRow,
    SpaceFingerprintRow,
)


def scope_version(session: Session, *, building: BuildingRow, floor: FloorRow | None) -> int:
    """The version a document of this scope (building, or one floor) is at."""
    if floor is None:
        st = session.get(OrganicBuildingStateRow, building.id)
        return st.fingerprint_version if st else 0
    fst = session.get(OrganicFloorStateRow, floor.id)
    return fst.fingerprint_version if fst else 0


def _space_entry(row: SpaceFingerprintRow, building: str) -> dict[str, Any]:
    pos = (
        [row.centroid_x, row.centroid_y]
        if row.centroid_x is not None and row.centroid_y is not None
        else None
    )
    return {
        "id": row.space_name,
        "version": row.version,
        "n_scans": row.n_scans,
        "position": pos,
        "pos_sum": [0.0, 0.0, 0],
        "building": building,
        "floor": row.floor_name,
        "aps": row.aps,
        "n_binds": row.n_binds,
    }


def fingerprint_document(
    session: Session,
    *,
    building: BuildingRow,
    floor: FloorRow | None = None,
    since: int = 0,
) -> dict[str, Any]:
    """The :mod:`oil.fingerprint.wire` document of a building (or one floor).

    ``since=0``: every fingerprinted space (no tombstones). ``since=v``: the spaces changed
    after ``v`` and the spaces removed after ``v``. ``version`` is the scope's version.
    A delta ``since`` a version newer than the scope's is answered as a full snapshot
    (``since`` 0), so a client can never apply a gap.
    """
    version = scope_version(session, building=building, floor=floor)
    if since > version:
        since = 0
    q = select(SpaceFingerprintRow).where(SpaceFingerprintRow.building_id == building.id)
    if floor is not None:
        q = q.where(SpaceFingerprintRow.floor_id == floor.id)
    if since > 0:
        q = q.where(SpaceFingerprintRow.version > since)
    else:
        q = q.where(SpaceFingerprintRow.removed.is_(False))
    rows = session.scalars(q.order_by(SpaceFingerprintRow.space_name)).all()
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "version": version,
        "since": since,
        "grid": {"lo": GRID.lo, "hi": GRID.hi},
        "encoding": "counts",
        "building": building.name,
        "floor": floor.name if floor is not None else None,
        "spaces": [_space_entry(r, building.name) for r in rows if not r.removed],
        "removed": sorted(r.space_name for r in rows if r.removed),
    }


def nearby_spaces(
    session: Session, *, bssids: Sequence[str], limit: int = 50
) -> list[dict[str, Any]]:
    """Fingerprinted spaces that heard any of ``bssids``, most shared APs first.

    Each entry: building, floor, space, shared (how many of the given APs), and the
    building's and floor's fingerprint versions (so a client knows what it must fetch).
    """
    aps = sorted({b.lower() for b in bssids})
    if not aps:
        return []
    shared = func.count(FingerprintApRow.bssid).label("shared")
    rows = session.execute(
        select(
            BuildingRow.name,
            SpaceFingerprintRow.floor_name,
            SpaceFingerprintRow.space_name,
            shared,
            SpaceFingerprintRow.floor_id,
            SpaceFingerprintRow.version,
        )
        .join(SpaceFingerprintRow, SpaceFingerprintRow.id == FingerprintApRow.fingerprint_id)
        .join(BuildingRow, BuildingRow.id == SpaceFingerprintRow.building_id)
        .where(FingerprintApRow.bssid.in_(aps), SpaceFingerprintRow.removed.is_(False))
        .group_by(
            BuildingRow.name,
            SpaceFingerprintRow.floor_name,
            SpaceFingerprintRow.space_name,
            SpaceFingerprintRow.floor_id,
            SpaceFingerprintRow.version,
        )
        .order_by(shared.desc(), BuildingRow.name, SpaceFingerprintRow.space_name)
        .limit(limit)
    ).all()
    floor_ids = {r[4] for r in rows if r[4] is not None}
    fver: dict[int, int] = defaultdict(int)
    if floor_ids:
        for st in session.scalars(
            select(OrganicFloorStateRow).where(OrganicFloorStateRow.floor_id.in_(floor_ids))
        ):
            fver[st.floor_id] = st.fingerprint_version
    return [
        {
            "building": b,
            "floor": f,
            "space": s,
            "shared": int(n),
            "version": int(v),
            "floor_version": fver.get(fid, 0) if fid is not None else 0,
        }
        for b, f, s, n, fid, v in rows
    ]
