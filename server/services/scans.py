"""Devices and raw WiFi scans (always kept: every derived table is rebuilt from them)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import Float, Integer, String, bindparam, func, insert, select
from sqlalchemy.dialects.postgresql import ARRAY
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from server.models import DeviceRow, ReadingRow, ScanRow, UserRow, table, utcnow


@dataclass(frozen=True, slots=True)
class ReadingData:
    bssid: str
    rssi: float
    frequency: int | None = None


@dataclass(frozen=True, slots=True)
class ScanData:
    timestamp: datetime
    readings: tuple[ReadingData, ...]


_Q_DEVICE = select(DeviceRow).where(
    DeviceRow.user_id == bindparam("u"), DeviceRow.client_id == bindparam("c")
)


def get_or_create_device(
    session: Session, *, user: UserRow, client_id: str, model: str
) -> DeviceRow:
    """The user's device ``client_id``; created (in a savepoint, race-safe) if new."""
    params = {"u": user.id, "c": client_id}
    device = session.scalar(_Q_DEVICE, params)
    if device is not None:
        if model and model != "unknown" and device.model != model:
            device.model = model
        return device
    try:
        with session.begin_nested():
            device = DeviceRow(user_id=user.id, client_id=client_id, model=model or "unknown")
            session.add(device)
    except IntegrityError:
        device = session.scalar(_Q_DEVICE, params)
        if device is None:  # pragma: no cover - the conflicting row must exist
            raise
    return device


_INSERT_SCANS = insert(table(ScanRow)).returning(table(ScanRow).c.id, sort_by_parameter_order=True)
_INSERT_READINGS = insert(table(ReadingRow))
_READING_COLS = ("scan_id", "bssid", "rssi", "frequency")
#: PostgreSQL: all of a request's readings in one statement, one array per column
#: (``INSERT ... SELECT * FROM unnest(...)``): an executemany costs the driver a round of
#: parameter handling per row (36 rows: 0.62-0.73 ms of CPU against 0.24-0.27 ms).
_READINGS_UNNEST = (
    func.unnest(
        bindparam("scan_id", type_=ARRAY(Integer)),
        bindparam("bssid", type_=ARRAY(String)),
        bindparam("rssi", type_=ARRAY(Float)),
        bindparam("frequency", type_=ARRAY(Integer)),
    )
    .table_valued(*_READING_COLS)
    .render_derived()
)
_INSERT_READINGS_PG = insert(table(ReadingRow)).from_select(
    list(_READING_COLS), select(*(_READINGS_UNNEST.c[c] for c in _READING_COLS))
)


def add_scans(session: Session, *, device: DeviceRow, scans: Sequence[ScanData]) -> list[int]:
    """Insert scans and their readings (two bulk statements, no commit); their ids in order."""
    if not scans:
        return []
    now = utcnow()
    conn = session.connection()  # Core (no ORM bulk-insert layer): the same statements
    ids = list(
        conn.scalars(
            _INSERT_SCANS,
            [{"device_id": device.id, "timestamp": s.timestamp, "received_at": now} for s in scans],
        )
    )
    if conn.dialect.name == "postgresql":
        if any(s.readings for s in scans):
            conn.execute(
                _INSERT_READINGS_PG,
                {
                    "scan_id": [sid for sid, s in zip(ids, scans, strict=True) for _ in s.readings],
                    "bssid": [r.bssid for s in scans for r in s.readings],
                    "rssi": [float(r.rssi) for s in scans for r in s.readings],
                    "frequency": [r.frequency for s in scans for r in s.readings],
                },
            )
        return ids
    rows = [
        {"scan_id": sid, "bssid": r.bssid, "rssi": float(r.rssi), "frequency": r.frequency}
        for sid, s in zip(ids, scans, strict=True)
        for r in s.readings
    ]
    if rows:
        conn.execute(_INSERT_READINGS, rows)
    return ids


def store_scans(
    session: Session, *, user: UserRow, client_id: str, model: str, scans: Sequence[ScanData]
) -> list[int]:
    """Store a batch of scans from one device in one transaction; their ids, in order."""
    device = get_or_create_device(session, user=user, client_id=client_id, model=model)
    ids = add_scans(session, device=device, scans=scans)
    session.commit()
    return ids


def scans_in_interval(
    session: Session, *, device: DeviceRow, start: datetime, end: datetime
) -> list[int]:
    """Ids of the device's uploaded scans with ``start <= timestamp <= end``, in time order."""
    return list(
        session.scalars(
            select(ScanRow.id)
            .where(
                ScanRow.device_id == device.id, ScanRow.timestamp >= start, ScanRow.timestamp <= end
            )
            .order_by(ScanRow.timestamp, ScanRow.id)
        )
    )
