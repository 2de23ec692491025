"""POST /v1/scans: batch upload, all-or-nothing, bad input named."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import func, select

from server.models import DeviceRow, ReadingRow, ScanRow

pytestmark = pytest.mark.usefixtures("no_derived_hooks")  # storage alone; see conftest

T0 = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)


def _post(client, token, auth, scans, client_id="phone-1"):
    return client.post(
        "/v1/scans",
        json={"device": {"client_id": client_id, "model": "m"}, "scans": scans},
        headers=auth(token),
    )


def test_upload_batch(app_client, user_token, auth, make_scan, app):
    scans = [make_scan(T0 + timedelta(seconds=i), n=4) for i in range(5)]
    r = _post(app_client, user_token, auth, scans)
    assert r.status_code == 201, r.text
    assert r.json()["count"] == 5 and len(set(r.json()["scan_ids"])) == 5
    r = _post(app_client, user_token, auth, scans[:1])
    with app.state.sessionmaker() as s:
        assert s.scalar(select(func.count()).select_from(ScanRow)) == 6
        assert s.scalar(select(func.count()).select_from(ReadingRow)) == 24
        assert s.scalar(select(func.count()).select_from(DeviceRow)) == 1
        reading = s.scalars(select(ReadingRow).order_by(ReadingRow.id)).first()
        assert reading.bssid == "00:11:22:33:44:00" and reading.rssi == -60.0
        scan = s.get(ScanRow, reading.scan_id)
        assert scan.timestamp == T0  # timezone-aware UTC on both back ends


def test_every_reading_is_stored_with_its_scan_and_values(
    app_client, user_token, auth, make_scan, app
):
    """Scans of different sizes, a reading without a frequency: each reading row keeps its
    scan, BSSID, RSSI and frequency, in upload order (PostgreSQL stores them with one
    array INSERT, SQLite with an executemany)."""
    scans = [
        make_scan(T0 + timedelta(seconds=i), n=n, rssi=-50.0 - i) for i, n in enumerate((1, 4, 2))
    ]
    del scans[1]["readings"][2]["frequency"]
    r = _post(app_client, user_token, auth, scans)
    assert r.status_code == 201, r.text
    ids = r.json()["scan_ids"]
    want = [
        (sid, x["bssid"], x["rssi"], x.get("frequency"))
        for sid, sc in zip(ids, scans, strict=True)
        for x in sc["readings"]
    ]
    with app.state.sessionmaker() as s:
        got = [
            (r.scan_id, r.bssid, r.rssi, r.frequency)
            for r in s.scalars(select(ReadingRow).order_by(ReadingRow.id))
        ]
    assert got == want


def test_bssids_are_normalised_to_lower_case(app_client, user_token, auth, make_scan, app):
    scan = make_scan(T0, n=1)
    scan["readings"][0]["bssid"] = "AA:BB:CC:DD:EE:FF"
    assert _post(app_client, user_token, auth, [scan]).status_code == 201
    with app.state.sessionmaker() as s:
        assert s.scalar(select(ReadingRow.bssid)) == "aa:bb:cc:dd:ee:ff"


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda s: s[1]["readings"][0].update(rssi=-130), "body.scans.1.readings.0.rssi"),
        (
            lambda s: s[1]["readings"][0].update(bssid="001122334455"),
            "body.scans.1.readings.0.bssid",
        ),
        (lambda s: s[1]["readings"][0].update(frequency=0), "body.scans.1.readings.0.frequency"),
        (lambda s: s[1].update(timestamp="yesterday"), "body.scans.1.timestamp"),
        (lambda s: s[1].update(readings=[s[1]["readings"][0]] * 2), "body.scans.1.readings"),
        (lambda s: s[1].update(extra=1), "body.scans.1.extra"),
    ],
)
def test_bad_scan_rejects_whole_batch(app_client, user_token, auth, make_scan, app, mutate, field):
    scans = [make_scan(T0 + timedelta(seconds=i)) for i in range(3)]
    mutate(scans)
    r = _post(app_client, user_token, auth, scans)
    assert r.status_code == 422, r.text
    assert r.json()["field"] == field
    with app.state.sessionmaker() as s:
        assert s.scalar(select(func.count()).select_from(ScanRow)) == 0


def test_empty_batch_is_422(app_client, user_token, auth):
    r = _post(app_client, user_token, auth, [])
    assert r.status_code == 422 and r.json()["field"] == "body.scans"
