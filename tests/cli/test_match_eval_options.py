"""``oil match eval --data sim`` options beyond the thesis: bad values are usage errors, and
the options reach the state graph and the matcher's configuration."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from cli.main import cli


@pytest.mark.parametrize(
    ("args", "name"),
    [(["--express-tolerance", "-1"], "express-tolerance"), (["--bend-sigma", "0"], "bend_sigma")],
)
def test_bad_option_values_are_usage_errors(args, name):
    res = CliRunner().invoke(cli, ["match", "eval", "--data", "sim", "--walks", "1", *args])
    assert res.exit_code == 2, res.output
    assert name in res.output


def test_bend_options_reach_the_graph_and_the_config(tmp_path):
    out = tmp_path / "out.json"
    args = ["match", "eval", "--data", "sim", "--walks", "2", "--floors", "2",
            "--rooms-per-side", "2", "--no-wifi", "--no-thesis", "--quiet",
            "--express-tolerance", "2.5", "--bend-sigma", "0.8", "--json", str(out)]  # fmt: skip
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())
    assert d["state_params"]["tolerance_m"] == 2.5 and d["config"]["bend_sigma"] == 0.8
    assert d["share_below_5m_at_120s_floor_equivalent"] >= d["share_below_5m_at_120s"]
    res = CliRunner().invoke(cli, [*args[:-6], "--no-bends", "--json", str(out)])
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())  # the thesis's straight express edges, no bend scoring
    assert d["state_params"]["tolerance_m"] == 1.0 and d["config"]["bend_sigma"] is None


@pytest.mark.parametrize("args", [["--floors", "0"], ["--rooms-per-side", "0"], ["--walks", "0"]])
def test_sizes_below_one_are_usage_errors(args):
    # --floors 0 used to reach generate_office_building and end in a ValueError traceback.
    res = CliRunner().invoke(cli, ["match", "eval", "--data", "sim", *args])
    assert res.exit_code == 2, res.output
    assert f"Invalid value for '{args[0]}'" in res.output


def test_a_missing_mall_site_is_a_one_line_error(tmp_path):
    # Without the ILC data (or with a wrong --site) this used to end in a traceback.
    args = ["match", "eval", "--data", "mall", "--site", str(tmp_path / "nowhere")]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 1 and isinstance(res.exception, SystemExit), res.output
    assert "Error: cannot read the mall site" in res.output and "(--site)" in res.output


def test_a_file_that_is_no_recording_is_a_one_line_error(tmp_path):
    # `oil match run` took it for a mall trace, read and built the mall site, then ended in
    # "ValueError: ... no TYPE_ACCELEROMETER lines" with a traceback.
    (tmp_path / "notes.txt").write_text("not a sensor log\n")
    args = ["match", "run", str(tmp_path / "notes.txt"), "--site", str(tmp_path / "nowhere")]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 1 and isinstance(res.exception, SystemExit), res.output
    assert "is neither a sensor log (CSV) nor a mall trace" in res.output


def test_an_output_that_cannot_be_written_is_a_one_line_error(tmp_path):
    from oil.floorplan.geojson import dumps_geojson
    from oil.sim.building import generate_office_building

    plan = tmp_path / "plan.geojson"
    plan.write_bytes(dumps_geojson(generate_office_building(floors=2, rooms_per_side=2)))
    blocked = tmp_path / "a-file"
    blocked.write_text("")  # a file where a folder should be made
    for args in (
        ["sim", "imu", "--out", str(blocked / "logs"), "--n", "1"],
        ["match", "simulate", str(plan), "--out", str(blocked / "walk.csv"), "--duration", "20"],
    ):
        res = CliRunner().invoke(cli, args)
        assert res.exit_code == 1 and isinstance(res.exception, SystemExit), (args, res.output)
        assert res.output.startswith("Error: cannot ") and str(blocked) in res.output


def _strict(text: str):
    """``json.loads`` refusing NaN / Infinity, as RFC 8259 (and jq, JavaScript) do."""

    def refuse(name: str):
        raise ValueError(f"{name} is not JSON")

    return json.loads(text, parse_constant=refuse)


def test_match_eval_writes_strict_json_with_null_for_inf(tmp_path, monkeypatch):
    # a salient-motion time of inf ("never within 5 m") was written as bare Infinity
    import oil.eval.matching_sim as sim

    def evaluate(net, **kwargs):
        return {"n_walks": 1, "time_to_5m_s": float("nan"), "salient": {"turn": {"0": np.inf}}}

    monkeypatch.setattr(sim, "evaluate", evaluate)
    out = tmp_path / "out.json"
    args = ["match", "eval", "--walks", "1", "--floors", "1", "--rooms-per-side", "1",
            "--no-thesis", "--quiet", "--json", str(out)]  # fmt: skip
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    doc = _strict(out.read_text())
    assert doc["salient"] == {"turn": {"0": None}} and doc["time_to_5m_s"] is None
    assert doc["n_walks"] == 1 and doc["state_params"]["tolerance_m"] > 0


def test_match_run_of_a_mall_trace_writes_its_summary_with_json(tmp_path, monkeypatch):
    # --json was silently ignored for a mall trace; the GeoJSON held bare NaN
    from types import SimpleNamespace

    import cli.match_mall as mm
    import oil.eval.mall_data as mall_data
    import oil.eval.mall_run as mall_run

    trace = tmp_path / "T1.txt"
    trace.write_text("a mall trace")
    monkeypatch.setattr(mall_data, "load_mall_trace", lambda p: SimpleNamespace(name="T1"))
    building = SimpleNamespace(floors=[SimpleNamespace(name="F2")])
    monkeypatch.setattr(mm, "_network", lambda site: (building, None))
    monkeypatch.setattr(mall_run, "train_site", lambda *a, **k: (None, None))
    est, tr = SimpleNamespace(floor="F2"), SimpleNamespace(floor="F2")
    errs = {k: np.array([1.0, 2.0, 6.0]) for k in ("fused", "fused_online", "wifi")}
    monkeypatch.setattr(mall_run, "run_trace", lambda *a: (est, tr, errs, None))
    monkeypatch.setattr(mall_run, "trajectory_rows", lambda e, m: [{"x": 1.0}] * 4)
    doc = {"type": "FeatureCollection", "features": [], "properties": {"p": float("nan")}}
    monkeypatch.setattr(mall_run, "trajectory_geojson", lambda *a: doc)
    monkeypatch.setattr(mall_run, "plot_track", lambda *a: None)
    out = tmp_path / "out"
    args = ["match", "run", str(trace), "--site", str(tmp_path), "--out", str(out),
            "--json", str(out / "s.json")]  # fmt: skip
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    s = _strict((out / "s.json").read_text())
    assert s["floor"] == s["truth_floor"] == "F2" and s["floor_hit"] and s["points_3hz"] == 4
    assert s["waypoint_errors"]["fused"] == {"waypoints": 3, "mean_m": 3.0, "median_m": 2.0,
                                             "p90_m": 5.2}  # fmt: skip
    assert _strict((out / "T1.geojson").read_text())["properties"] == {"p": None}


def test_match_run_through_a_bad_server_url_is_a_usage_error(tmp_path):
    log = tmp_path / "walk.csv"
    log.write_text("# oil-sensor-log v1\n")
    args = ["match", "run", str(log), "--building", "b", "--server", "http://[::1",
            "--token", "t", "--labeller", str(log)]  # fmt: skip
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 2 and "is not a URL" in res.output, res.output  # was a traceback


def test_mall_options_set_the_config_and_bad_ones_are_usage_errors(tmp_path):
    from cli.match_mall import mall_config

    cfg = mall_config(["wifi_blend=true", "wifi-mixture-bandwidth=0.75",
                       "wifi_blend_weights=0.5,1", "adaptive_k=none", "folds=3"])  # fmt: skip
    assert cfg.wifi_blend and cfg.wifi_mixture_bandwidth == 0.75 and cfg.folds == 3
    assert cfg.wifi_blend_weights == (0.5, 1.0) and cfg.adaptive_k is None
    assert mall_config([]) == mall_config(["wifi_blend=off"])  # the defaults
    assert not mall_config([]).wifi_support_joint_eps  # the tenth round's option, off
    assert mall_config(["wifi_support_joint_eps=true"]).wifi_support_joint_eps
    for bad, name in [("wifi_blendd=true", "wifi_blendd"), ("wifi_blend=maybe", "wifi_blend"),
                      ("folds=2.5", "folds"), ("displacement=1", "displacement"),
                      ("wifi_blend", "KEY=VALUE")]:  # fmt: skip
        args = ["match", "eval", "--data", "mall", "--site", str(tmp_path / "nowhere"),
                "--mall-option", bad]  # fmt: skip
        res = CliRunner().invoke(cli, args)
        assert res.exit_code == 2, (bad, res.output)  # before the site is read
        assert "--mall-option" in res.output and name in res.output, (bad, res.output)


def test_match_run_through_an_unreachable_server_is_one_line(tmp_path, monkeypatch):
    import client._client as funnel

    monkeypatch.setattr(funnel.time, "sleep", lambda s: None)  # the retries, without waiting
    log = tmp_path / "walk.csv"
    log.write_text("# oil-sensor-log v1\n")
    args = ["match", "run", str(log), "--building", "b", "--server", "http://127.0.0.1:9",
            "--token", "t", "--labeller", str(log),
            "--device-cache", str(tmp_path / "c")]  # fmt: skip
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 1, res.output  # was NoResponseError's traceback
    assert res.output.startswith(
        "Error: cannot get the route network of 'b' from http://127.0.0.1:9"
    )
    assert res.exception is None or isinstance(res.exception, SystemExit)
