"""``oil match eval --data sim`` options beyond the thesis: bad values are usage errors, and
the options reach the state graph and the matcher's configuration."""

from __future__ import annotations

import json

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
