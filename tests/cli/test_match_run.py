"""``oil match simulate`` and ``oil match run LOG`` on a sensor log, end to end: a generated
two-floor building, one simulated walk through the IMU simulator, a small CRF labeller."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from cli.main import cli


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    from oil.floorplan.geojson import dumps_geojson
    from oil.motion.features import FeatureConfig, extract, labels_at
    from oil.motion.labeller import MotionLabeller
    from oil.sim.building import generate_office_building
    from oil.sim.imu import simulate_many

    d = tmp_path_factory.mktemp("match_run")
    b = generate_office_building(seed=0, floors=2, rooms_per_side=3, stairwells=1)
    (d / "building.geojson").write_bytes(dumps_geojson(b))
    recs = simulate_many(2, seed=3, duration_s=40.0)
    tables = [extract(r.log, FeatureConfig()) for r in recs]
    labels = [
        labels_at(r.sample_t, r.sample_labels, t.frame_t) for r, t in zip(recs, tables, strict=True)
    ]
    MotionLabeller(max_iterations=20).fit([r.log for r in recs], labels, tables).save(
        d / "labeller.zip"
    )
    res = CliRunner().invoke(
        cli,
        [
            "match",
            "simulate",
            str(d / "building.geojson"),
            "--out",
            str(d / "walk.csv"),
            "--seed",
            "1",
            "--duration",
            "45",
        ],
    )
    assert res.exit_code == 0, res.output
    return d


def _run(d, routes, out):
    args = ["match", "run", str(d / "walk.csv"), "--routes", str(routes), "--labeller",
            str(d / "labeller.zip"), "--truth", str(d / "walk.truth.json"), "--out", str(out),
            "--json", str(out / "summary.json")]  # fmt: skip
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    return json.loads((out / "summary.json").read_text())


def test_run_sensor_log_writes_trajectory_png_and_summary(setup):
    d = setup
    s = _run(d, d / "building.geojson", d / "out")
    assert s["motions"] > 3 and s["observations"] >= s["motions"] - 2
    assert s["states"] > 0 and s["recoveries"] >= 0
    assert set(s["truth"]) >= {"median_error_m", "mean_error_m", "final_error_m"}
    gj = json.loads((d / "out" / "walk.geojson").read_text())
    pts = [f for f in gj["features"] if f["properties"]["feature_type"] == "estimate"]
    # 3 Hz rows over the whole log: time, x, y (geometry), floor, space, probability
    assert len(pts) == s["rows_3hz"] >= int(3 * s["duration_s"])
    times = [p["properties"]["t"] for p in pts]
    assert times == sorted(times) and times[1] - times[0] == pytest.approx(1 / 3, abs=1e-3)
    for p in pts:
        assert {"floor", "space", "probability"} <= set(p["properties"])
        assert p["properties"]["floor"] in ("F1", "F2")
        assert 0.0 <= p["properties"]["probability"] <= 1.0
    lines = [f for f in gj["features"] if f["properties"]["feature_type"] == "trajectory"]
    assert {f["properties"]["floor"] for f in lines} == set(s["floors"])
    assert (d / "out" / "walk.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_from_a_network_file_gives_the_same_trajectory(setup, tmp_path):
    from cli.match_sensor import _from_file

    d = setup
    net = _from_file(d / "building.geojson").net
    (tmp_path / "net.geojson").write_text(json.dumps(net.to_geojson()))
    a = _run(d, d / "building.geojson", tmp_path / "a")
    b = _run(d, tmp_path / "net.geojson", tmp_path / "b")
    assert b["network"].startswith("network") and b["states"] == a["states"]
    ga = json.loads((tmp_path / "a" / "walk.geojson").read_text())
    gb = json.loads((tmp_path / "b" / "walk.geojson").read_text())
    assert ga["features"] == gb["features"]


def test_run_sensor_log_needs_a_labeller_and_one_network(setup):
    d = setup
    res = CliRunner().invoke(cli, ["match", "run", str(d / "walk.csv"), "--routes",
                                   str(d / "building.geojson")])  # fmt: skip
    assert res.exit_code != 0 and "--labeller" in res.output
    res = CliRunner().invoke(cli, ["match", "run", str(d / "walk.csv"), "--labeller",
                                   str(d / "labeller.zip")])  # fmt: skip
    assert res.exit_code != 0 and "--routes" in res.output


def test_run_with_a_building_from_the_service_matches_the_file(setup, app, admin_token, user_token,
                                                               tmp_path):  # fmt: skip
    """``--building NAME``: the route network comes from a live service through the SDK's
    device cache, and the trajectory equals the one matched on the same building's file."""
    from client import OilClient
    from oil.floorplan.geojson import load_geojson
    from tests.server.faults import live_server

    d = setup
    name = load_geojson((d / "building.geojson").read_bytes()).building.name
    local = _run(d, d / "building.geojson", tmp_path / "file")
    with live_server(app) as base:
        with OilClient(base_url=base, token=admin_token, timeout=120.0) as admin:
            admin.import_floorplan(name, d / "building.geojson", format="geojson")
        out = tmp_path / "service"
        args = ["match", "run", str(d / "walk.csv"), "--building", name, "--server", base,
                "--token", user_token, "--device-cache", str(tmp_path / "cache"),
                "--labeller", str(d / "labeller.zip"), "--truth", str(d / "walk.truth.json"),
                "--out", str(out), "--json", str(out / "summary.json")]  # fmt: skip
        res = CliRunner().invoke(cli, args)
        assert res.exit_code == 0, res.output
    remote = json.loads((out / "summary.json").read_text())
    assert remote["network"].startswith("service") and remote["states"] == local["states"]
    assert remote["truth"] == local["truth"]
    est = [
        json.loads((p / "walk.geojson").read_text())["features"] for p in (tmp_path / "file", out)
    ]
    pick = [[f for f in fs if f["properties"]["feature_type"] == "estimate"] for fs in est]
    assert pick[0] == pick[1]
