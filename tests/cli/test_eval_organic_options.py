"""``oil eval organic sim|uji``: data options (density, devices, held-out scans; Fig. 3-8)."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from cli.eval import organic as eval_organic
from oil.eval.organic_study import SimBinds, UjiBinds
from oil.sim.building import generate_office_building
from oil.sim.devices import THESIS_DEVICES
from oil.sim.organic import simulated_organic_binds
from oil.sim.rf import RFModel, place_access_points
from oil.sim.users import SpaceGraph


def test_binds_per_space_sets_the_number_of_binds():
    b = generate_office_building(0, floors=1, rooms_per_side=3)
    rf = RFModel(b, place_access_points(b, seed=0), seed=0)
    rooms = len(SpaceGraph(b).rooms)
    ob = simulated_organic_binds(
        b, rf, THESIS_DEVICES, n_binds=5, scans_per_bind=2, seed=0, binds_per_space=3
    )
    assert ob.n_binds == 3 * rooms
    assert len(np.unique(ob.space)) > 1
    with pytest.raises(ValueError, match="binds_per_space"):
        simulated_organic_binds(b, rf, THESIS_DEVICES, binds_per_space=0)


def test_load_sim_with_density_and_one_device_model():
    # a one-floor building keeps this fast; the command uses 4 floors, 10 rooms a side
    ob = SimBinds(floors=1, rooms_per_side=3, binds_per_space=2, devices=("N810",)).load()
    assert ob.n_binds == 2 * len(ob.space_names)
    assert set(ob.device.tolist()) == {0}  # every bind from the one model
    mixed = SimBinds(floors=1, rooms_per_side=3, binds_per_space=2).load()
    assert len(set(mixed.device.tolist())) > 1


def test_load_sim_fresh_held_out_is_one_test_set_for_every_density():
    sparse = SimBinds(floors=1, rooms_per_side=3, binds_per_space=1, held_out="fresh").load()
    dense = SimBinds(floors=1, rooms_per_side=3, binds_per_space=3, held_out="fresh").load()
    np.testing.assert_array_equal(sparse.test_rssi, dense.test_rssi)
    np.testing.assert_array_equal(sparse.test_space, dense.test_space)
    own = SimBinds(floors=1, rooms_per_side=3, binds_per_space=3).load()
    np.testing.assert_array_equal(own.vectors, dense.vectors)  # same training binds
    assert len(own.test_rssi) != len(sparse.test_rssi)


def test_cli_binds_per_space_in_json(tmp_path):
    out = tmp_path / "r.json"
    res = CliRunner().invoke(
        eval_organic,
        [
            "sim",
            "--binds-per-space",
            "1",
            "--devices",
            "N810,N810b",
            "--local-binds",
            "24",
            "--p-errors",
            "",
            "--d-star",
            "12",
            "--prompting-runs",
            "0",
            "--json",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    r = json.loads(out.read_text())
    assert r["n_binds"] == r["n_spaces"] == 128
    assert r["binds_per_space_option"] == 1 and r["sim_devices"] == "N810,N810b"
    assert r["mean_binds_per_bound_space"] > 1  # random rooms: some get none, some several
    # seeded: 13 erroneous binds of 128
    contrast, thesis = r["filters"]["contrast_m3_k24"], r["filters"]["thesis_d12"]
    assert (contrast["n_erroneous"], contrast["n_rejected"]) == (13, 10)
    assert (r["precision"], r["recall"]) == (1.0, pytest.approx(10 / 13))
    assert (thesis["n_rejected"], thesis["precision"]) == (13, pytest.approx(10 / 13))
    assert r["mean_binds_per_bound_space"] == pytest.approx(32 / 21)
    assert r["local_binds"] == 24 and r["headline_filter"] == "contrast_m3_k24"
    assert set(r["filters"]) == {"thesis_d12", "contrast_m3_k24"}


@pytest.mark.parametrize(
    "args, message",
    [
        (["uji", "x.csv", "--binds-per-space", "4"], "No such option '--binds-per-space'"),
        (["sim", "--binds-per-space", "4", "--max-binds", "10"], "not both"),
        (["sim", "--binds-per-space", "0"], "binds-per-space"),
        (["sim", "--devices", "N810,iPhone"], "iPhone"),
        (["uji", "x.csv", "--devices", "N810"], "No such option '--devices'"),
        (["sim", "--local-binds", "0"], "local-binds"),
        (["uji", "x.csv", "--held-out", "fresh"], "'fresh' is not one of 'binds', 'whole'"),
        (["sim", "--held-out", "train"], "held-out"),
    ],
)
def test_cli_rejects_bad_density_options(tmp_path, args, message):
    res = CliRunner().invoke(eval_organic, [*args, "--json", str(tmp_path / "r.json")])
    assert res.exit_code == 2, res.output
    assert message in res.output
    assert "Traceback" not in res.output


def _tiny_uji_csv(path, spaces=(3, 3, 2, 2, 1), scans=4):
    """A UJIIndoorLoc-format CSV: ``spaces[k]`` binds (users) in space k on one floor, bind j
    the only one to hear WAP j."""
    n_b = sum(spaces)
    cols = [f"WAP{j + 1:03d}" for j in range(n_b)] + [
        "LONGITUDE",
        "LATITUDE",
        "FLOOR",
        "BUILDINGID",
        "SPACEID",
        "RELATIVEPOSITION",
        "USERID",
        "PHONEID",
        "TIMESTAMP",
    ]
    lines, j = [",".join(cols)], 0
    for k, n in enumerate(spaces):
        for u in range(n):
            for s in range(scans):
                rssi = ["-50" if i == j else "100" for i in range(n_b)]
                lines.append(
                    ",".join(
                        [
                            *rssi,
                            f"{5.0 * k}",
                            "0",
                            "0",
                            "0",
                            f"{k + 1}",
                            "1",
                            f"{u + 1}",
                            "1",
                            f"{100 * j + s}",
                        ]
                    )
                )
            j += 1
    path.write_text("\n".join(lines) + "\n")
    return path


def test_cli_uji_whole_binds_held_out(tmp_path):
    csv = _tiny_uji_csv(tmp_path / "uji.csv")
    own = UjiBinds(csv).load()
    whole = UjiBinds(csv, held_out="whole", held_out_fraction=0.25).load()
    assert own.n_binds == 11 and whole.n_binds == 11 - 3
    held = set(np.flatnonzero(~np.isnan(whole.test_rssi).all(0)).tolist())
    assert len(held) == 3 and not held & set(np.flatnonzero((whole.vectors > -100).any(0)))
    out = tmp_path / "r.json"
    res = CliRunner().invoke(
        eval_organic,
        [
            "uji",
            str(csv),
            "--held-out",
            "whole",
            "--held-out-fraction",
            "0.25",
            "--p-errors",
            "0,0.5",
            "--d-star",
            "12",
            "--prompting-runs",
            "0",
            "--json",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    r = json.loads(out.read_text())
    assert r["uji_held_out"] == "whole" and r["uji_held_out_fraction"] == 0.25
    assert r["n_binds"] == 8 and r["n_test_scans"] == 12 and r["sim_held_out"] is None
    res = CliRunner().invoke(
        eval_organic,
        [
            "uji",
            str(csv),
            "--p-errors",
            "",
            "--d-star",
            "12",
            "--prompting-runs",
            "0",
            "--json",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    r = json.loads(out.read_text())
    assert r["uji_held_out"] == "binds" and r["uji_held_out_fraction"] is None
    assert r["n_binds"] == 11


@pytest.mark.parametrize(
    "args, message",
    [
        (["sim", "--held-out", "whole"], "'whole' is not one of 'binds', 'fresh'"),
        (["uji", "x.csv", "--held-out", "all"], "held-out"),
        (
            ["uji", "x.csv", "--held-out", "whole", "--held-out-fraction", "1"],
            "held-out-fraction",
        ),
    ],
)
def test_cli_rejects_bad_uji_held_out_options(tmp_path, args, message):
    res = CliRunner().invoke(eval_organic, [*args, "--json", str(tmp_path / "r.json")])
    assert res.exit_code == 2, res.output
    assert message in res.output
    assert "Traceback" not in res.output
