"""The demo's steps against a temporary database through the app's transport (no port)."""

from __future__ import annotations

import socket
from datetime import UTC, datetime

import numpy as np
import pytest

from client import OilClient


@pytest.fixture
def demo_clients(app_client, admin_token, user_token):
    def make(token, **kw):
        return OilClient(
            base_url="http://testserver", token=token, transport=app_client._transport, **kw
        )

    return make(admin_token), make(user_token, device_id="demo-phone", device_model="sim")


@pytest.mark.parametrize("db_backend", ["sqlite"], indirect=True)
def test_demo_steps_import_and_bind_and_rerun(demo_clients, capsys):
    from cli.demo import DEMO_BUILDING, print_summary, run_demo_steps

    admin, user = demo_clients
    first = run_demo_steps(admin, user, seed=3, n_binds=24)  # timed in bench/bench_demo.py
    assert first.report.plan_version == 1 and first.report.floors == 3
    assert sum(n for _, _, n in first.floors) == first.report.spaces > 20
    assert len(first.binds) == 24 and not any(b.replayed for b in first.binds)
    assert all(1 <= b.scan_count <= 5 and b.building == DEMO_BUILDING for b in first.binds)
    assert {b.status for b in first.binds} <= {"pending", "accepted", "rejected"}
    assert any(b.status == "accepted" for b in first.binds)
    # the binds are the organic simulator's: several users' devices, some binds erroneous
    assert set(first.truth) == {b.id for b in first.binds}
    assert all(first.truth[b.id]["claimed"] == b.space for b in first.binds)
    assert any(t["erroneous"] for t in first.truth.values())
    assert len({b.device for b in first.binds}) >= 2
    # statuses are the server's, now
    assert [b.status for b in first.binds] == [user.bind(b.id).status for b in first.binds]
    assert first.device_fixes and all(f.result.space is not None for f in first.device_fixes)

    again = run_demo_steps(admin, user, seed=3, n_binds=24)  # re-runnable
    assert again.report.plan_version == 2
    assert [b.id for b in again.binds] == [b.id for b in first.binds]
    assert [b.space for b in again.binds] == [b.space for b in first.binds]
    assert all(b.replayed for b in again.binds)
    # what this re-run's own walk knows is consistent with the stored binds it replays
    assert all(
        again.truth[i]["claimed"] == b.space for b in again.binds if (i := b.id) in again.truth
    )
    print_summary(again, base_url="http://127.0.0.1:8000")
    out = capsys.readouterr().out
    assert DEMO_BUILDING in out and "/docs" in out and "replayed" in out
    assert "accepted" in out and "filter" in out


def test_simulated_phone_scans_the_simulated_rf():
    from cli.demo import SimulatedPhone
    from cli.sim_server import bssid
    from oil.sim.building import generate_office_building
    from oil.sim.devices import THESIS_DEVICES
    from oil.sim.rf import RFModel, place_access_points

    b = generate_office_building(seed=0, floors=2, rooms_per_side=4)
    rf = RFModel(b, place_access_points(b, seed=0), seed=0)
    room = next(s for s in b.floors[0].spaces if s.polygon is not None)
    phone = SimulatedPhone(rf, next(iter(THESIS_DEVICES.values())))
    t = datetime(2026, 1, 1, tzinfo=UTC)
    scan = phone.scan(room.centroid, b.floors[0].level, t, np.random.default_rng(0))
    assert scan.timestamp == t and scan.readings
    known = {bssid(a): a for a in rf.ap_ids}
    assert all(r.bssid in known and -120 <= r.rssi <= 0 for r in scan.readings)
    assert all(r.frequency in (2437, 5180) for r in scan.readings)
    # the strongest reading comes from an access point on the scan's own floor
    best = max(scan.readings, key=lambda r: r.rssi)
    assert known[best.bssid].startswith(b.floors[0].name + "-")


def test_busy_port_is_detected_and_reported():
    from click.testing import CliRunner

    from cli.demo import demo
    from cli.serve import port_in_use

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        assert port_in_use("127.0.0.1", port)
        result = CliRunner().invoke(demo, ["--port", str(port), "--database", "unused.db"])
    assert result.exit_code != 0 and "already in use" in result.output


def test_start_server_takes_an_ephemeral_port_and_serves_the_map(tmp_path):
    import httpx

    from cli.demo import start_server
    from server.main import create_app
    from server.settings import Settings

    app = create_app(Settings(database_url=f"sqlite:///{tmp_path}/d.db", migrate_on_start=False))
    server, thread, base = start_server(app, "127.0.0.1", 0)
    try:
        assert base.startswith("http://127.0.0.1:") and not base.endswith(":0")
        r = httpx.get(f"{base}/ui/")
        assert r.status_code == 200 and "js/app.js" in r.text
        assert "unsafe-inline" not in r.headers["content-security-policy"]
    finally:
        server.should_exit = True
        thread.join(10)
    assert not thread.is_alive()
