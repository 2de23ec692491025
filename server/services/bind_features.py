"""Per-bind features in SQL: a bind's scans summarised once, when it is stored.

The mean RSSI per AP (the bind vector of §3.2.1, for the filter) and its counts on the
1 dB grid (for the fingerprint), :func:`oil.fingerprint.counts.features_from_readings`,
stored in ``bind_features``.
"""

from __future__ import annotations

from sqlalchemy import insert, select
from sqlalchemy.orm import Session

from oil.fingerprint.counts import Features, Readings, features_from_readings
from server.models import BindFeatureRow, BindRow, BindScanRow, ReadingRow, table

_INSERT_FEATURES = insert(table(BindFeatureRow))


def new_bind_features(session: Session, *, bind_id: int, readings: Readings | None) -> Features:
    """Compute and store the features of a bind stored in this transaction: from the
    inline ``readings`` it was stored with (one Core INSERT; no ORM object to flush), or
    from its linked scans."""
    if readings is None:
        row = bind_features(session, bind=_get_bind(session, bind_id), new=True)
        return Features(row.n_scans, row.mean, row.counts)
    f = features_from_readings(readings)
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
        Readings(
            [r[0] for r in heard], [r[1].lower() for r in heard], [r[2] for r in heard], n_scans
        )
    )
    row = BindFeatureRow(bind_id=bind.id, n_scans=f.n_scans, mean=f.mean, counts=f.counts)
    session.add(row)
    return row


def _get_bind(session: Session, bind_id: int) -> BindRow:
    bind = session.get(BindRow, bind_id)
    assert bind is not None
    return bind
