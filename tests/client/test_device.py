"""``OilDevice`` when the device's storage fails under it: a full disk (simulated by the
writes raising what SQLite and the OS raise then) must cost what it cannot keep, never a
read the server answered or the word of a write the outbox holds."""

from __future__ import annotations

import errno
import sqlite3
from datetime import datetime, timedelta
from pathlib import Path

import pytest

from client import (
    DeviceCache,
    LocalStorageError,
    NoResponseError,
    OilDevice,
    OilError,
    Outbox,
    Position,
)
from client._sqlite import SQLiteFile
from tests.client.conftest import offline_client
from tests.client.test_prefetch import scan
from tests.client.test_reference_scans import QUERIES, _post_all
from tests.server import conftest as _server_fixtures

imported = _server_fixtures.imported
post_bind = _server_fixtures.post_bind
make_bind = _server_fixtures.make_bind

T0 = datetime(2026, 1, 2, 9, 30)


def _scans() -> list[dict]:
    reading = {"bssid": "aa:bb:cc:00:00:01", "rssi": -60.0}
    return [{"timestamp": (T0 + timedelta(seconds=10)).isoformat() + "Z", "readings": [reading]}]


def _full(*args, **kwargs):
    raise sqlite3.OperationalError("database or disk is full")


def test_a_full_disk_costs_the_cached_copy_not_the_read(
    imported, post_bind, make_bind, oil_client, user_token, tmp_path, monkeypatch, caplog
):
    post_bind(make_bind("1-A"))
    device = OilDevice(oil_client(user_token), cache=tmp_path)
    monkeypatch.setattr(DeviceCache, "put", _full)
    # each raised sqlite3.OperationalError after the server had answered
    assert device.coverage("tiny", "1").version >= 1
    assert [s.id for s in device.fingerprints("tiny").spaces] == ["1-A"]
    assert device.routes("tiny").n_nodes > 0
    heard = {"00:11:22:33:44:00": -60, "00:11:22:33:44:01": -65}
    assert device.prefetch(heard).fetched == [("tiny", "1")]
    assert device.cache.entries() == [] and "cannot cache coverage" in caplog.text
    device.close()
    off = OilDevice(offline_client(user_token), cache=tmp_path)
    with pytest.raises(NoResponseError):  # nothing was kept
        off.coverage("tiny", "1")
    off.close()


def test_a_full_disk_after_a_bind_is_queued_does_not_say_it_failed(
    imported, post_bind, oil_client, user_token, tmp_path, monkeypatch
):
    _post_all(post_bind)
    now = [1000.0]
    device = OilDevice(oil_client(user_token), cache=tmp_path, clock=lambda: now[0])
    device.prefetch(scan(QUERIES[0]))
    device.localize(scan(QUERIES[0]))  # the estimate the bind teaches the radius scale with
    write_text = Path.write_text

    def full_for_the_scale(self, *args, **kwargs):
        if self.parent == tmp_path and self.suffix == ".tmp":
            raise OSError(errno.ENOSPC, "No space left on device")
        return write_text(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full_for_the_scale)
    # the scale's file write raised OSError out of submit_bind, the bind already queued
    d = device.submit_bind("1-C", T0, T0 + timedelta(minutes=1), scans=_scans(), building="tiny")
    assert d.state == "delivered", d.error
    assert device.localizer.radius_scale_ is not None  # learned, kept in memory
    assert not (tmp_path / "radius_scale.json").exists()
    device.close()


def test_an_outbox_that_cannot_be_written_after_delivery_replays(
    imported, oil_client, user_token, tmp_path, monkeypatch
):
    device = OilDevice(oil_client(user_token), cache=tmp_path)
    with monkeypatch.context() as m:
        m.setattr(Outbox, "done", _full)
        d = device.submit_bind(
            "1-A", T0, T0 + timedelta(minutes=1), scans=_scans(), building="tiny"
        )
        assert d.state == "delivered" and d.bind is not None and not d.bind.replayed
        assert [p.state for p in device.pending()] == ["queued"]  # kept: it is sent again
    (again,) = device.flush()  # a replay on the server, then gone
    assert again.state == "delivered" and again.bind.replayed and again.bind.id == d.bind.id
    assert device.pending() == []
    device.close()


def _no_room_for_more(device: OilDevice) -> None:
    """The outbox file may not grow (SQLite's own "database or disk is full")."""
    db = device.outbox._db
    (pages,) = db.execute("PRAGMA page_count").fetchone()
    db.execute(f"PRAGMA max_page_count={pages}")


def test_a_bind_the_full_outbox_cannot_take_is_a_local_storage_error(
    imported, oil_client, user_token, tmp_path
):
    device = OilDevice(oil_client(user_token), cache=tmp_path)
    _no_room_for_more(device)
    big = [dict(s, readings=s["readings"] * 2000) for s in _scans()]  # more than a page
    with pytest.raises(LocalStorageError) as info:
        device.submit_bind("1-A", T0, T0 + timedelta(minutes=1), scans=big, building="tiny")
    err = info.value
    assert isinstance(err, OilError) and "nothing was queued" in str(err)
    assert isinstance(err.__cause__, sqlite3.OperationalError)
    assert "full" in str(err.__cause__)
    assert err.path == device.outbox.path and err.bind_id is not None and len(err.scan_ids) == 1
    assert device.pending() == []  # not queued, so not sent later either
    device.outbox._db.execute("PRAGMA max_page_count=1073741823")  # room again
    d = device.submit_bind(
        "1-A",
        T0,
        T0 + timedelta(minutes=1),
        scans=_scans(),
        building="tiny",
        bind_id=err.bind_id,
    )
    assert d.state == "delivered" and d.id == err.bind_id and not d.bind.replayed
    device.close()


@pytest.mark.parametrize("write", ["scans", "survey", "positions"])
def test_every_outbox_write_on_a_full_disk_raises_local_storage_error(
    write, oil_client, user_token, tmp_path, monkeypatch
):
    device = OilDevice(oil_client(user_token), cache=tmp_path)
    device.client.register_device()  # the positions' device id, before the disk fills
    device.reports_positions = True
    enospc = OSError(errno.ENOSPC, "No space left on device")

    def full(self, fn):
        raise enospc

    monkeypatch.setattr(SQLiteFile, "run", full)
    calls = {
        "scans": lambda: device.upload_scans(_scans()),
        "survey": lambda: device.submit_survey(
            "tiny", "1", [(T0, 1.0, 5.0), (T0 + timedelta(seconds=20), 9.0, 5.0)], _scans()
        ),
        "positions": lambda: device.report_positions(
            [Position(building="tiny", floor="1", x=1.0, y=2.0, time=T0)]
        ),
    }
    with pytest.raises(LocalStorageError, match="nothing was queued") as info:
        calls[write]()
    assert info.value.__cause__ is enospc
    assert f"cannot store the {write}" in str(info.value)
    assert len(info.value.scan_ids) == (0 if write == "positions" else 1)
    monkeypatch.undo()
    assert device.pending() == []
    device.close()
