"""Fingerprints in SQL: per-bind features, per-space rebuilds, versioned wire documents.

A bind's scans are summarised once, when it is stored (:func:`bind_features`): the mean
RSSI per AP (the bind vector of §3.2.1, for the filter) and its counts on the 1 dB grid
(for the fingerprint). A space's fingerprint is the sum of the counts of its *accepted*
binds (§2.3.2: adding a bind updates only its space's counts), stored in
``space_fingerprints`` with the building fingerprint version at which it last changed; a
space that loses its last accepted bind keeps a ``removed`` tombstone so that deltas carry
the deletion.

:func:`fingerprint_document` serves the :mod:`oil.fingerprint.wire` ``counts`` format
(a full snapshot for ``since=0``, else the spaces changed after ``since`` plus removals),
so a client merges it with :func:`oil.fingerprint.wire.merge_wire` as is.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy import bindparam, delete, func, insert, select, update
from sqlalchemy.orm import Session
from sqlalchemy.orm.util import identity_key

from oil.fingerprint.estimators import RSSIGrid
from oil.fingerprint.wire import FORMAT, FORMAT_VERSION
from server.models import (
    BindFeatureRow,
    BindRow,
    BindScanRow,
    BuildingRow,
    FingerprintApRow,
    FloorRow,
    OrganicBuildingStateRow,
    OrganicFloorStateRow,
    ReadingRow,
    SpaceFingerprintRow,
    SpaceRow,
    utcnow,
)

#: The grid every stored count lives on (-110..0 dBm, what real phones report, Table 4.2).
GRID = RSSIGrid()


# --------------------------------------------------------------------------- counts


def trim(row: np.ndarray) -> list[int]:
    """``[first_bin, c_first, ..., c_last]`` (the wire form's run-length trimming)."""
    nz = np.flatnonzero(row)
    if nz.size == 0:
        return [0]
    lo, hi = int(nz[0]), int(nz[-1])
    return [lo, *(int(v) for v in row[lo : hi + 1])]


def untrim(enc: Sequence[int], n_bins: int = GRID.n_bins) -> np.ndarray:
    row = np.zeros(n_bins, dtype=np.int64)
    lo = int(enc[0])
    vals = np.asarray(enc[1:], dtype=np.int64)
    row[lo : lo + len(vals)] = vals
    return row


def _add_trimmed(a: list[int], b: Sequence[int]) -> list[int]:
    """Two ``[first_bin, c...]`` rows added (result possibly with zero ends)."""
    na, nb = len(a) - 1, len(b) - 1
    if nb <= 0:
        return a
    if na <= 0:
        return list(b)
    la, lb = int(a[0]), int(b[0])
    lo = min(la, lb)
    row = [0] * (max(la + na, lb + nb) - lo)
    for i in range(na):
        row[la - lo + i] += a[1 + i]
    for i in range(nb):
        row[lb - lo + i] += b[1 + i]
    return [lo, *row]


def _retrim(enc: list[int]) -> list[int]:
    a, b = 1, len(enc) - 1
    while a <= b and not enc[a]:
        a += 1
    if a > b:
        return [0]
    while not enc[b]:
        b -= 1
    return [int(enc[0]) + a - 1, *map(int, enc[a : b + 1])]


def sum_counts(parts: Iterable[dict[str, list[int]]]) -> dict[str, list[int]]:
    """Sum trimmed count dictionaries AP by AP (plain lists: a fingerprint has tens of
    APs of tens of bins, where array set-up per AP cost more than the sums)."""
    acc: dict[str, list[int]] = {}
    for part in parts:
        for ap, enc in part.items():
            cur = acc.get(ap)
            acc[ap] = list(enc) if cur is None else _add_trimmed(cur, enc)
    return {ap: _retrim(acc[ap]) for ap in sorted(acc)}


@dataclass(frozen=True, slots=True)
class Features:
    n_scans: int
    mean: dict[str, float]
    counts: dict[str, list[int]]


def features_from_readings(
    scan_ids: Sequence[int], bssids: Sequence[str], rssi: Sequence[float], n_scans: int
) -> Features:
    """Mean dBm per AP and 1 dB counts per AP from a bind's readings.

    Plain Python: a bind has tens of readings, where array set-up costs more than the
    arithmetic (3x faster than the former numpy version on 3 scans x 12 APs, same result).
    """
    # One reading per (scan, AP): a repeated BSSID in one scan is averaged first.
    per: dict[tuple[int, str], list[float]] = {}
    for sid, ap, v in zip(scan_ids, bssids, rssi, strict=True):
        e = per.get((sid, ap))
        if e is None:
            per[(sid, ap)] = [float(v), 1.0]
        else:
            e[0] += float(v)
            e[1] += 1.0
    by_ap: dict[str, list[float]] = {}
    for key in sorted(per, key=lambda k: k[0]):  # scans in id order (stable within)
        s, c = per[key]
        by_ap.setdefault(key[1], []).append(s / c)
    lo, top = GRID.lo, GRID.n_bins - 1
    mean: dict[str, float] = {}
    counts: dict[str, list[int]] = {}
    for ap in sorted(by_ap):
        vals = by_ap[ap]
        tot = 0.0
        for x in vals:
            tot += x
        mean[ap] = round(tot / len(vals), 3)
        bins = [min(max(round(x) - lo, 0), top) for x in vals]  # GRID.index (half to even)
        b0 = min(bins)
        row = [0] * (max(bins) - b0 + 1)
        for b in bins:
            row[b - b0] += 1
        counts[ap] = [b0, *row]
    return Features(n_scans=int(n_scans), mean=mean, counts=counts)


_INSERT_FEATURES = insert(BindFeatureRow.__table__)


def new_bind_features(session: Session, *, bind_id: int) -> Features:
    """Compute and store the features of a bind stored in this transaction from the
    inline scans it was stored with (one Core INSERT; no ORM object to flush)."""
    inline = session.info.get("oil_inline_readings", {}).get(bind_id)
    if inline is None:
        row = bind_features(session, bind=session.get(BindRow, bind_id), new=True)
        return Features(row.n_scans, row.mean, row.counts)
    f = features_from_readings(*inline)
    session.connection().execute(
        _INSERT_FEATURES,
        {"bind_id": bind_id, "n_scans": f.n_scans, "mean": f.mean, "counts": f.counts},
    )
    return f


def bind_features(session: Session, *, bind: BindRow, new: bool = False) -> BindFeatureRow:
    """The stored features of ``bind``, computed from its scans on first use (one query:
    the bind's scans left-joined to their readings). ``new``: known to have none yet."""
    if not new:
        row = session.get(BindFeatureRow, bind.id)
        if row is not None:
            return row
    inline = session.info.get("oil_inline_readings", {}).get(bind.id) if new else None
    if inline is not None:  # the scans it was stored with (server.services.binds)
        f = features_from_readings(*inline)
    else:
        rows = (
            session.connection()
            .execute(
                select(BindScanRow.scan_id, ReadingRow.bssid, ReadingRow.rssi)
                .outerjoin(ReadingRow, ReadingRow.scan_id == BindScanRow.scan_id)
                .where(BindScanRow.bind_id == bind.id)
            )
            .all()
        )
        n_scans = len({r[0] for r in rows})
        heard = [r for r in rows if r[1] is not None]
        f = features_from_readings(
            [r[0] for r in heard], [r[1].lower() for r in heard], [r[2] for r in heard], n_scans
        )
    row = BindFeatureRow(bind_id=bind.id, n_scans=f.n_scans, mean=f.mean, counts=f.counts)
    session.add(row)
    return row


# --------------------------------------------------------------------------- state rows


def building_state(
    session: Session, *, building_id: int, lock: bool = False
) -> OrganicBuildingStateRow:
    """The building's organic state row, created if missing; ``lock`` takes it FOR UPDATE
    (the per-building serialisation point of the bind transaction on PostgreSQL)."""
    q = select(OrganicBuildingStateRow).where(OrganicBuildingStateRow.building_id == building_id)
    if lock:
        q = q.with_for_update()
    row = session.scalar(q)
    if row is not None:
        return row
    from sqlalchemy.exc import IntegrityError

    try:
        with session.begin_nested():
            session.add(OrganicBuildingStateRow(building_id=building_id, fingerprint_version=0))
    except IntegrityError:
        pass  # created concurrently: fine
    row = session.scalar(q.execution_options(populate_existing=True))
    assert row is not None
    return row


def floor_state(session: Session, *, floor: FloorRow, lock: bool = False) -> OrganicFloorStateRow:
    """The floor's organic state row, created if missing; ``lock`` takes it FOR UPDATE
    (the bind transaction's serialisation point: binds of one floor — hence of one space
    and its neighbours — are filtered one after the other; other floors run in parallel)."""
    q = select(OrganicFloorStateRow).where(OrganicFloorStateRow.floor_id == floor.id)
    if lock:
        q = q.with_for_update()
    elif (row := session.get(OrganicFloorStateRow, floor.id)) is not None:
        return row
    row = session.scalar(q)
    if row is not None:
        return row
    from sqlalchemy.exc import IntegrityError

    try:
        with session.begin_nested():
            session.add(
                OrganicFloorStateRow(
                    floor_id=floor.id,
                    building_id=floor.building_id,
                    fingerprint_version=0,
                    coverage_version=0,
                    voronoi={},
                )
            )
    except IntegrityError:
        pass  # created concurrently: fine
    row = session.scalar(q.execution_options(populate_existing=True))
    assert row is not None
    return row


_Q_LOCK_FLOOR = (
    select(OrganicFloorStateRow.floor_id)
    .where(OrganicFloorStateRow.floor_id == bindparam("fid"))
    .with_for_update()
)


def lock_floor_state(session: Session, *, floor_id: int) -> None:
    """Take the floor's state row ``FOR UPDATE`` (created if missing) without loading it
    (its Voronoi JSON is read only when coverage changes)."""
    if session.connection().scalar(_Q_LOCK_FLOOR, {"fid": floor_id}) is None:
        floor = session.get(FloorRow, floor_id)
        assert floor is not None
        floor_state(session, floor=floor, lock=True)


_FST = OrganicFloorStateRow.__table__
_Q_FLOOR_VERSION = (
    update(_FST)
    .where(_FST.c.floor_id == bindparam("fid"))
    .values(fingerprint_version=bindparam("v"), updated_at=bindparam("now"))
)


def set_floor_fingerprint_version(session: Session, *, floor_id: int, version: int) -> None:
    """The floor's fingerprint version (the building version of its last change)."""
    row = session.identity_map.get(identity_key(OrganicFloorStateRow, floor_id))
    if row is not None:
        row.fingerprint_version = version
        return
    session.connection().execute(_Q_FLOOR_VERSION, {"fid": floor_id, "v": version, "now": utcnow()})


_BST = OrganicBuildingStateRow.__table__
#: Prebuilt Core statements (bound parameters, compiled once; no ORM bulk-update path).
_Q_NEXT_VERSION = (
    update(_BST)
    .where(_BST.c.building_id == bindparam("bid"))
    .values(fingerprint_version=_BST.c.fingerprint_version + 1, updated_at=bindparam("now"))
    .returning(_BST.c.fingerprint_version)
)


def next_fingerprint_version(session: Session, *, building_id: int) -> int:
    """Increment and return the building's fingerprint version. The row stays locked until
    commit, so versions are handed out in commit order (``since`` deltas never miss one)."""
    params = {"bid": building_id, "now": utcnow()}
    v = session.connection().execute(_Q_NEXT_VERSION, params).scalar_one_or_none()
    if v is None:  # first time for this building
        building_state(session, building_id=building_id)
        v = session.connection().execute(_Q_NEXT_VERSION, params).scalar_one()
    obj = session.identity_map.get(identity_key(OrganicBuildingStateRow, building_id))
    if obj is not None:
        session.expire(obj)
    return int(v)


# --------------------------------------------------------------------------- rebuild


def accepted_counts(session: Session, *, space_id: int) -> tuple[dict[str, list[int]], int, int]:
    """``(counts, n_scans, n_binds)`` summed over the accepted binds of a space."""
    rows = (
        session.connection()
        .execute(
            select(BindFeatureRow.counts, BindFeatureRow.n_scans)
            .join(BindRow, BindRow.id == BindFeatureRow.bind_id)
            .where(BindRow.space_id == space_id, BindRow.status == "accepted")
        )
        .all()
    )
    return sum_counts(r[0] for r in rows), int(sum(r[1] for r in rows)), len(rows)


_FP = SpaceFingerprintRow
_Q_FP_CORE = select(_FP.id, _FP.aps, _FP.n_scans, _FP.n_binds, _FP.removed).where(
    _FP.building_id == bindparam("bid"), _FP.space_name == bindparam("name")
)


_FPT = SpaceFingerprintRow.__table__
_Q_FP_ADD = (
    update(_FPT)
    .where(_FPT.c.id == bindparam("fp"))
    .values(
        aps=bindparam("aps"),
        n_scans=bindparam("n_scans"),
        n_binds=bindparam("n_binds"),
        version=bindparam("version"),
        space_id=bindparam("space_id"),
        floor_id=bindparam("floor_id"),
        floor_name=bindparam("floor_name"),
        centroid_x=bindparam("cx"),
        centroid_y=bindparam("cy"),
        updated_at=bindparam("now"),
    )
)


def add_to_fingerprint(
    session: Session,
    *,
    space: SpaceRow,
    floor_name: str,
    counts: dict[str, list[int]],
    n_scans: int,
    version: int,
) -> bool:
    """§2.3.2: one accepted bind joins a space's live fingerprint — its counts are added
    (Core: one SELECT, one UPDATE, the AP index only for new APs). False: the space has
    no live fingerprint yet (the caller rebuilds it)."""
    cur = session.connection().execute(_Q_FP_CORE, {"bid": space.building_id, "name": space.name})
    row = cur.first()
    if row is None or row[4]:
        return False
    fid, aps, old_scans, old_binds, _ = row
    new = sum_counts([aps, counts])
    session.connection().execute(
        _Q_FP_ADD,
        {
            "fp": fid,
            "aps": new,
            "n_scans": old_scans + n_scans,
            "n_binds": old_binds + 1,
            "version": version,
            "space_id": space.id,
            "floor_id": space.floor_id,
            "floor_name": floor_name,
            "cx": space.centroid_x,
            "cy": space.centroid_y,
            "now": utcnow(),
        },
    )
    obj = session.identity_map.get(identity_key(_FP, fid))
    if obj is not None:
        session.expire(obj)
    added = sorted(set(new) - set(aps))
    if added:
        session.execute(
            insert(FingerprintApRow), [{"fingerprint_id": fid, "bssid": ap} for ap in added]
        )
    return True


def current_fingerprint(session: Session, *, space: SpaceRow) -> SpaceFingerprintRow | None:
    """The stored fingerprint row of a space (live or tombstone), if any."""
    return session.scalar(
        select(SpaceFingerprintRow).where(
            SpaceFingerprintRow.building_id == space.building_id,
            SpaceFingerprintRow.space_name == space.name,
        )
    )


def store_fingerprint(
    session: Session,
    *,
    space: SpaceRow,
    floor_name: str,
    counts: dict[str, list[int]],
    n_scans: int,
    n_binds: int,
    version: int,
    row: SpaceFingerprintRow | None | bool = False,
) -> bool:
    """Write a space's fingerprint (a tombstone if it has no accepted bind left).

    ``row``: the space's current row if already loaded (None: known to have none).
    Returns whether anything changed (only then is the row stamped with ``version``).
    """
    if row is False:
        row = current_fingerprint(session, space=space)
    removed = n_binds == 0
    if row is None:
        if removed:
            return False
        row = SpaceFingerprintRow(building_id=space.building_id, space_name=space.name)
        session.add(row)
    elif (
        row.removed == removed
        and row.aps == counts
        and row.n_scans == n_scans
        and row.n_binds == n_binds
        and row.space_id == space.id
        and row.floor_id == space.floor_id
        and row.centroid_x == space.centroid_x
        and row.centroid_y == space.centroid_y
    ):
        return False
    row.space_id, row.floor_id, row.floor_name = space.id, space.floor_id, floor_name
    row.version, row.removed = version, removed
    row.n_scans, row.n_binds = n_scans, n_binds
    row.centroid_x, row.centroid_y = space.centroid_x, space.centroid_y
    old_aps = set(row.aps or {}) if row.id is not None else set()
    row.aps = {} if removed else counts
    row.updated_at = utcnow()
    session.flush()
    # The AP index changes only where the set of heard APs does.
    new_aps = set() if removed else set(counts)
    if old_aps - new_aps:
        session.execute(
            delete(FingerprintApRow).where(
                FingerprintApRow.fingerprint_id == row.id,
                FingerprintApRow.bssid.in_(sorted(old_aps - new_aps)),
            )
        )
    if new_aps - old_aps:
        session.execute(
            insert(FingerprintApRow),
            [{"fingerprint_id": row.id, "bssid": ap} for ap in sorted(new_aps - old_aps)],
        )
    return True


def tombstone_orphans(session: Session, *, building_id: int, version: int) -> int:
    """Mark fingerprints whose space disappeared (re-import) as removed at ``version``."""
    n = 0
    for row in session.scalars(
        select(SpaceFingerprintRow).where(
            SpaceFingerprintRow.building_id == building_id,
            SpaceFingerprintRow.space_id.is_(None),
            SpaceFingerprintRow.removed.is_(False),
        )
    ):
        row.removed, row.version, row.aps, row.n_binds, row.n_scans = True, version, {}, 0, 0
        session.execute(delete(FingerprintApRow).where(FingerprintApRow.fingerprint_id == row.id))
        n += 1
    return n


# --------------------------------------------------------------------------- serving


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
