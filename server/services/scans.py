"""Devices and raw WiFi scans (always kept: every derived table is rebuilt from them)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import bindparam, insert, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from server.models import DeviceRow, ReadingRow, ScanRow, UserRow, utcnow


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
    stmt = _Q_DEVICE.params(u=user.id, c=client_id)
    device = session.scalar(stmt)
    if device is not None:
        if model and model != "unknown" and device.model != model:
            device.model = model
        return device
    try:
        with session.begin_nested():
            device = DeviceRow(user_id=user.id, client_id=client_id, model=model or "unknown")
            session.add(device)
    except IntegrityError:
        device = session.scalar(stmt)
        if device is None:  # pragma: no cover - the conflicting row must exist
            raise
    return device


_INSERT_SCANS = insert(ScanRow.__table__).returning(
    ScanRow.__table__.c.id, sort_by_parameter_order=True
)
_INSERT_READINGS = insert(ReadingRow.__table__)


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
