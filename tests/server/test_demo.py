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
    first = run_demo_steps(admin, user, seed=3, n_binds=4)
    assert first.report.plan_version == 1 and first.report.floors == 3
    assert sum(n for _, _, n in first.floors) == first.report.spaces > 20
    assert len(first.binds) == 4 and not any(b.replayed for b in first.binds)
    assert all(b.scan_count == 5 and b.building == DEMO_BUILDING for b in first.binds)
    assert {b.status for b in first.binds} <= {"pending", "accepted", "rejected"}
    again = run_demo_steps(admin, user, seed=3, n_binds=4)  # re-runnable
    assert again.report.plan_version == 2
    assert [b.id for b in again.binds] == [b.id for b in first.binds]
    assert all(b.replayed for b in again.binds)
    print_summary(again, base_url="http://127.0.0.1:8000")
    out = capsys.readouterr().out
    assert DEMO_BUILDING in out and "/docs" in out and "replayed" in out


def test_simulated_scans_follow_log_distance():
    from cli.demo import LogDistanceAPs

    aps = LogDistanceAPs(
        xy=np.array([[0.0, 0.0], [30.0, 0.0]]),
        level=np.array([0, 0]),
        bssids=("0a:00:00:00:00:01", "0a:00:00:00:00:02"),
        noise_db=0.0,
    )
    scan = aps.scan((2.0, 0.0), 0, datetime(2026, 1, 1, tzinfo=UTC), np.random.default_rng(0))
    rssi = {r.bssid: r.rssi for r in scan.readings}
    assert rssi["0a:00:00:00:00:01"] == pytest.approx(round(-40 - 30 * np.log10(2)))
    assert rssi["0a:00:00:00:00:01"] > rssi["0a:00:00:00:00:02"]
    assert all(-120 <= r.rssi <= 0 for r in scan.readings)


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
