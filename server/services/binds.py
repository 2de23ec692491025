"""Interval binds: storage, idempotency on the client UUID, and the after-store seam.

The seam: :data:`AFTER_BIND_STORED` is a list of hooks ``hook(session, bind)`` run by
:func:`after_bind_stored` inside the transaction that stores a new bind, after its scans
are linked and before commit. Later issues append the erroneous-bind filter (which may set
``bind.status``/``bind.cluster``/``bind.filter_details``), the fingerprint rebuild of the
bind's space and the floor's Voronoi update there; a hook that raises rolls the whole bind
back. Hooks must be idempotent per bind and touch only that space, its neighbours and its
floor.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import bindparam, func, insert, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, make_transient_to_detached

from server.models import (
    BindRow,
    BindScanRow,
    BindStatus,
    BuildingRow,
    DeviceRow,
    SpaceRow,
    UserRow,
    utcnow,
)
from server.problems import Conflict, InvalidInput, NotFound
from server.services.scans import ScanData, add_scans, get_or_create_device, scans_in_interval

BindHook = Callable[[Session, BindRow], None]

#: Hooks run on every newly stored bind, in order, in the storing transaction.
AFTER_BIND_STORED: list[BindHook] = []
#: Hooks run once that transaction has committed (in-process caches; must not raise
#: for the bind's sake: the bind is stored).
AFTER_BIND_COMMITTED: list[Callable[[Session], None]] = []
#: Hooks run after that transaction rolled back (in-process caches; must not raise).
AFTER_BIND_ROLLED_BACK: list[Callable[[Session], None]] = []


def _rolled_back(session: Session) -> None:
    session.rollback()
    for hook in AFTER_BIND_ROLLED_BACK:
        hook(session)


def after_bind_stored(session: Session, bind: BindRow) -> None:
    """Run the registered hooks on a just-stored bind (same transaction)."""
    for hook in AFTER_BIND_STORED:
        hook(session, bind)


@dataclass(frozen=True, slots=True)
class BindOutcome:
    bind: BindRow
    created: bool  #: False: an idempotent replay of an earlier request


_Q_BIND_ID = select(BindRow.id).where(BindRow.client_uuid == bindparam("u"))
_INSERT_BIND = insert(BindRow.__table__).returning(BindRow.__table__.c.id)
_INSERT_BIND_SCANS = insert(BindScanRow.__table__)


def find_bind(session: Session, *, client_uuid: uuid.UUID) -> BindRow | None:
    # A Core existence check first: the common case (a new bind) builds no ORM object.
    bid = session.connection().scalar(_Q_BIND_ID, {"u": client_uuid})
    return None if bid is None else session.get(BindRow, bid)


#: ``session.info`` key: ``{bind id: (scan_ids, bssids, rssi, n_scans)}`` of the inline
#: scans a bind was stored with, so the hooks need not read them back.
INLINE_READINGS = "oil_inline_readings"


def get_bind(session: Session, *, client_uuid: uuid.UUID, user: UserRow) -> BindRow:
    """A bind by its UUID; users see their own binds, admins all."""
    bind = find_bind(session, client_uuid=client_uuid)
    if bind is None or (user.role != "admin" and bind.user_id != user.id):
        raise NotFound(f"no bind {client_uuid}", field="path.bind_id")
    return bind


_Q_BUILDING_SPACE = (
    select(BuildingRow, SpaceRow)
    .join(SpaceRow, SpaceRow.building_id == BuildingRow.id)
    .where(BuildingRow.name == bindparam("b"), SpaceRow.name == bindparam("s"))
)


def resolve_space(
    session: Session, *, building: str | None, space: str
) -> tuple[BuildingRow, SpaceRow]:
    """The building and space a bind names (building optional if the name is unique)."""
    if building is not None:
        # One query for both rows (the common case); the building alone only on a miss.
        hit = session.execute(_Q_BUILDING_SPACE, {"b": building, "s": space}).first()
        if hit is not None:
            return hit[0], hit[1]
        b = session.scalar(select(BuildingRow).where(BuildingRow.name == building))
        if b is None:
            raise NotFound(f"unknown building {building!r}", field="body.building")
        raise NotFound(f"unknown space {space!r} in building {building!r}", field="body.space")
    matches = list(session.scalars(select(SpaceRow).where(SpaceRow.name == space).limit(2)))
    if not matches:
        raise NotFound(f"unknown space {space!r}", field="body.space")
    if len(matches) > 1:
        raise InvalidInput(
            f"space name {space!r} exists in several buildings; give 'building'",
            field="body.building",
        )
    s = matches[0]
    b = session.get(BuildingRow, s.building_id)
    assert b is not None
    return b, s


def _replay(
    existing: BindRow, *, user: UserRow, space: str, start: datetime, end: datetime
) -> BindOutcome:
    if existing.user_id != user.id:
        raise Conflict("this bind id is already taken", field="body.id", code="bind-id-taken")
    if existing.space_name != space or existing.start_time != start or existing.end_time != end:
        raise Conflict(
            "this bind id was already used for a different bind (space or interval differ)",
            field="body.id",
            code="bind-id-reused",
        )
    return BindOutcome(existing, created=False)


def create_bind(
    session: Session,
    *,
    user: UserRow,
    client_uuid: uuid.UUID,
    building: str | None,
    space: str,
    start: datetime,
    end: datetime,
    client_id: str,
    model: str,
    scans: Sequence[ScanData] | None,
    max_seconds: float,
) -> BindOutcome:
    """Store an interval bind with its scans in one transaction (idempotent on the UUID).

    Inline ``scans`` are stored as raw scans of the device; without them the device's
    uploaded scans in [start, end] are linked. A repeat of the same UUID returns the first
    bind and stores nothing; a concurrent duplicate is caught by the unique constraint.
    """
    existing = find_bind(session, client_uuid=client_uuid)
    if existing is not None:
        return _replay(existing, user=user, space=space, start=start, end=end)
    if end < start:
        raise InvalidInput("end is before start", field="body.end")
    if (end - start).total_seconds() > max_seconds:
        raise InvalidInput(
            f"bind interval is {(end - start).total_seconds():.0f} s, longer than the "
            f"maximum {max_seconds:.0f} s",
            field="body.end",
            code="interval-too-long",
        )
    if scans is not None:
        for i, s in enumerate(scans):
            if not start <= s.timestamp <= end:
                raise InvalidInput(
                    "scan timestamp outside the bind interval [start, end]",
                    field=f"body.scans.{i}.timestamp",
                )
    building_row, space_row = resolve_space(session, building=building, space=space)
    try:
        device = get_or_create_device(session, user=user, client_id=client_id, model=model)
        if scans is not None:
            scan_ids = add_scans(session, device=device, scans=scans)
            inline = (
                [sid for sid, sc in zip(scan_ids, scans, strict=True) for _ in sc.readings],
                [r.bssid.lower() for sc in scans for r in sc.readings],
                [float(r.rssi) for sc in scans for r in sc.readings],
                len(scan_ids),
            )
        else:
            scan_ids = scans_in_interval(session, device=device, start=start, end=end)
            if not scan_ids:
                raise InvalidInput(
                    "no scans given and this device uploaded none in [start, end]",
                    field="body.scans",
                    code="no-scans",
                )
        # Core INSERT ... RETURNING id, then the row enters the session as persistent
        # (no unit-of-work INSERT; the hooks and the answer read the ORM object).
        values: dict[str, Any] = {
            "client_uuid": client_uuid,
            "user_id": user.id,
            "device_id": device.id,
            "building_id": building_row.id,
            "space_id": space_row.id,
            "space_name": space_row.name,
            "start_time": start,
            "end_time": end,
            "received_at": utcnow(),
            "status": BindStatus.PENDING.value,
            "cluster": None,
            "filter_details": {},
            "orphaned": False,
            "status_version": None,
        }
        conn = session.connection()
        bind = BindRow(id=conn.execute(_INSERT_BIND, values).scalar_one(), **values)
        make_transient_to_detached(bind)
        session.add(bind)
        conn.execute(_INSERT_BIND_SCANS, [{"bind_id": bind.id, "scan_id": sid} for sid in scan_ids])
        if scans is not None:
            session.info.setdefault(INLINE_READINGS, {})[bind.id] = inline
        try:
            after_bind_stored(session, bind)
        finally:
            session.info.get(INLINE_READINGS, {}).pop(bind.id, None)
        session.commit()
        for committed in AFTER_BIND_COMMITTED:
            committed(session)
        session.info.setdefault(SCAN_COUNTS, {})[bind.id] = len(scan_ids)
        # The identity map holds objects weakly: keep the rows the answer reads, so it
        # starts no new transaction after the commit (on SQLite: no writer lock again).
        session.info.setdefault("oil_keep", []).extend((building_row, space_row, device))
    except IntegrityError:
        # Lost a race with an identical request: the unique constraint on client_uuid
        # fired. Nothing of ours is kept; answer with the winner's bind.
        _rolled_back(session)
        existing = find_bind(session, client_uuid=client_uuid)
        if existing is None:
            raise
        return _replay(existing, user=user, space=space, start=start, end=end)
    except BaseException:
        _rolled_back(session)
        raise
    return BindOutcome(bind, created=True)


#: ``session.info`` key: ``{bind id: scan count}`` of the binds this session stored, so
#: answering after the commit starts no new transaction (on SQLite: no second trip through
#: the writer lock).
SCAN_COUNTS = "oil_scan_counts"


def bind_scan_count(session: Session, *, bind: BindRow) -> int:
    known = session.info.get(SCAN_COUNTS, {}).get(bind.id)
    if known is not None:
        return int(known)
    return int(
        session.scalar(
            select(func.count()).select_from(BindScanRow).where(BindScanRow.bind_id == bind.id)
        )
        or 0
    )


def device_client_id(session: Session, *, bind: BindRow) -> str:
    dev = session.get(DeviceRow, bind.device_id)
    return dev.client_id if dev is not None else ""


# Derived state (filter, fingerprints, coverage, routes; issues 3-5) hooks onto the seams.
from server.services import organic as _organic

_organic.register()
