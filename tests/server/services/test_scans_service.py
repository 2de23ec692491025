"""add_scans: one multi-row INSERT for the scans, ids in parameter order (both back ends)."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

from sqlalchemy import event, select

from server.auth import create_token
from server.models import ReadingRow, ScanRow, UserRow
from server.services.scans import ReadingData, ScanData, add_scans, get_or_create_device


def test_add_scans_batches_and_returns_ids_in_order(engine, session):
    create_token(session, name="u", role="user")
    user = session.scalar(select(UserRow))
    dev = get_or_create_device(session, user=user, client_id="c", model="m")
    session.flush()
    t0 = datetime(2026, 1, 1, tzinfo=UTC)
    # Out-of-order and repeated timestamps: ids must follow the parameters, not the times.
    times = [t0 + timedelta(seconds=s) for s in (5, 1, 3, 1)]
    scans = [ScanData(t, (ReadingData(f"b{i}", -50.0 - i),)) for i, t in enumerate(times)]
    seen: list[str] = []
    listener = lambda *a: seen.append(a[2])  # noqa: E731
    event.listen(engine, "before_cursor_execute", listener)
    try:
        ids = add_scans(session, device=dev, scans=scans)
    finally:
        event.remove(engine, "before_cursor_execute", listener)
    assert len(set(ids)) == 4
    rows = dict(session.execute(select(ScanRow.id, ScanRow.timestamp)).all())
    assert [rows[i].replace(tzinfo=UTC) for i in ids] == times
    reading = dict(session.execute(select(ReadingRow.scan_id, ReadingRow.bssid)).all())
    assert [reading[i] for i in ids] == ["b0", "b1", "b2", "b3"]
    if engine.dialect.name == "sqlite":
        assert sum("INSERT INTO scans" in s for s in seen) == 1
