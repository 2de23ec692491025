"""Serving reference scans: the accepted binds' individual scans, per space.

The default localizer (``oil.localize.defaults.make_localizer("oil")``, a
:class:`~oil.localize.hybrid.HybridLocalizer`) fuses the fingerprints' naive Bayes with a
k-NN over individual reference scans. A device that has the fingerprints only runs the
hierarchical half alone; with this document it runs the same localizer as the in-process
evaluation. A scan's position is its space's centroid (a bind says which space, not where
in it).

The document (``oil.reference_scans``, version 1) is compressed sparse rows: ``aps`` the
BSSIDs and ``spaces`` the space names it uses; per scan ``space`` (an index into
``spaces``) and ``ptr`` (its readings are ``ap[ptr[i]:ptr[i+1]]`` / ``rssi[...]``, indices
into ``aps`` and whole dBm). Only readings: no device, user or time. At most
``per_space`` scans per space, the latest. It is versioned by the scope's fingerprint
version (the accepted binds change only with it).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from server.models import (
    BindRow,
    BindScanRow,
    BindStatus,
    BuildingRow,
    FloorRow,
    ReadingRow,
    ScanRow,
    SpaceRow,
)
from server.services.fingerprints import scope_version

FORMAT = "oil.reference_scans"
FORMAT_VERSION = 1
#: Default and largest ``per_space`` (scans kept per space, the latest).
DEFAULT_PER_SPACE = 100
MAX_PER_SPACE = 1000


def _rows(
    session: Session, *, building: BuildingRow, floor: FloorRow | None
) -> list[tuple[str, int, str, float]]:
    """(space, scan id, bssid, rssi) of the accepted binds' scans, latest scan first."""
    q = (
        select(BindRow.space_name, ScanRow.id, ReadingRow.bssid, ReadingRow.rssi)
        .join(BindScanRow, BindScanRow.bind_id == BindRow.id)
        .join(ScanRow, ScanRow.id == BindScanRow.scan_id)
        .join(ReadingRow, ReadingRow.scan_id == ScanRow.id)
        .where(
            BindRow.building_id == building.id,
            BindRow.status == BindStatus.ACCEPTED.value,
            BindRow.orphaned.is_(False),
            BindRow.space_id.is_not(None),
        )
        .order_by(BindRow.space_name, ScanRow.timestamp.desc(), ScanRow.id.desc())
    )
    if floor is not None:
        q = q.join(SpaceRow, SpaceRow.id == BindRow.space_id).where(SpaceRow.floor_id == floor.id)
    return [(s, int(i), b, float(r)) for s, i, b, r in session.execute(q).all()]


def reference_scan_document(
    session: Session,
    *,
    building: BuildingRow,
    floor: FloorRow | None = None,
    per_space: int = DEFAULT_PER_SPACE,
) -> dict[str, Any]:
    """The ``oil.reference_scans`` document of a building (or one floor): see the module."""
    rows = _rows(session, building=building, floor=floor)
    doc: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "version": scope_version(session, building=building, floor=floor),
        "building": building.name,
        "floor": floor.name if floor is not None else None,
        "per_space": per_space,
    }
    if not rows:
        return {**doc, "aps": [], "spaces": [], "space": [], "ptr": [0], "ap": [], "rssi": []}
    space_of, scan_id, bssid, rssi = zip(*rows, strict=True)
    spaces, s_idx = np.unique(np.asarray(space_of), return_inverse=True)
    aps, a_idx = np.unique(np.asarray(bssid), return_inverse=True)
    scan = np.asarray(scan_id, dtype=np.int64)
    # rows are grouped by scan (ordered by space, then the scan's time): a scan starts
    # where the scan id changes; within its space, a scan's rank is its recency
    start = np.flatnonzero(np.r_[True, scan[1:] != scan[:-1]])
    scan_space = s_idx.ravel()[start]
    first = np.flatnonzero(np.r_[True, scan_space[1:] != scan_space[:-1]])
    rank = np.arange(start.size) - np.repeat(first, np.diff(np.r_[first, start.size]))
    keep = rank < per_space
    ends = np.r_[start[1:], len(rows)]
    lengths = (ends - start)[keep]
    sel = np.flatnonzero(np.repeat(keep, ends - start))  # the kept scans' readings
    return {
        **doc,
        "aps": aps.tolist(),
        "spaces": spaces.tolist(),
        "space": scan_space[keep].tolist(),
        "ptr": np.r_[0, np.cumsum(lengths)].tolist(),
        "ap": a_idx.ravel()[sel].tolist(),
        "rssi": np.rint(np.asarray(rssi)[sel]).astype(int).tolist(),
    }
