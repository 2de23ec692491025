"""Motion evaluations: data-set adapters, ablation columns, turn truth, CLI end to end."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from oil.datasets import hapt_file, ilc_site
from oil.eval import motion as ev
from oil.motion.features import FeatureTable


def test_parse_ids():
    assert ev.parse_ids("1-3,7") == {1, 2, 3, 7}
    assert ev.parse_ids(None) is None
    with pytest.raises(ValueError):
        ev.parse_ids("a-b")


def test_window_columns():
    names = ("acc_var@1", "acc_var@2", "acc_var@16", "pres_net@4", "pres_net@16")
    tab = FeatureTable(names, ("equal",) * 5, np.zeros((1, 5)), np.zeros(1))
    assert ev.window_columns(tab, "short") == ("acc_var@1", "pres_net@4")
    assert ev.window_columns(tab, "long") == ("acc_var@16", "pres_net@16")
    assert ev.window_columns(tab, "all") == names


def test_cli_sim_train_eval(tmp_path):
    from cli.motion import motion
    from cli.sim import sim_imu

    r = CliRunner()
    out = r.invoke(
        sim_imu,
        [
            "--seed",
            "3",
            "--out",
            str(tmp_path / "sim"),
            "--n",
            "2",
            "--duration",
            "40",
            "--no-compare",
        ],
    )
    assert out.exit_code == 0, out.output
    assert (tmp_path / "sim" / "sim-000.labels.csv").exists()
    out = r.invoke(
        motion,
        [
            "train",
            "--logs",
            str(tmp_path / "sim"),
            "--out",
            str(tmp_path / "m.zip"),
            "--max-iterations",
            "20",
        ],
    )
    assert out.exit_code == 0, out.output
    out = r.invoke(
        motion,
        [
            "eval",
            "--model",
            str(tmp_path / "m.zip"),
            "--sim",
            "1",
            "--seed",
            "5",
            "--duration",
            "30",
            "--json",
            str(tmp_path / "e.json"),
            "--png",
            str(tmp_path / "png"),
        ],
    )
    assert out.exit_code == 0, out.output
    res = json.loads((tmp_path / "e.json").read_text())
    # seeded, 20 iterations on one simulated trace: weak, but exactly this weak
    assert res["n_frames"] == 116
    assert res["f_compensated"] == pytest.approx(0.531, abs=0.04)
    assert res["f_uncompensated"] == pytest.approx(0.508, abs=0.04)
    assert res["f_macro"] == pytest.approx(0.363, abs=0.04)
    walk, stand = (res["per_class"][c] for c in ("Walking,Straight,Flat", "Standing,Straight,Flat"))
    assert (walk["support"], walk["recall"]) == (49, 1.0)
    assert (stand["support"], stand["f"]) == (21, pytest.approx(0.976, abs=0.03))
    assert (tmp_path / "png" / "motion_confusion_sim.png").exists()


def test_cli_errors(tmp_path):
    from cli.motion import motion

    r = CliRunner()
    out = r.invoke(motion, ["train", "--out", str(tmp_path / "m.zip")])
    assert out.exit_code == 2 and "exactly one" in out.output
    bad = tmp_path / "bad.zip"
    bad.write_text("x")
    out = r.invoke(motion, ["eval", "--model", str(bad), "--sim", "1"])
    assert out.exit_code == 1 and "not an OIL motion model" in out.output
    out = r.invoke(motion, ["train", "--sim", "1", "--people", "x-y", "--out", str(bad)])
    assert out.exit_code == 2


@pytest.mark.data(hapt_file())
def test_hapt_smoke():
    items = ev.hapt_items(hapt_file(), {1, 2})
    assert len(items) >= 2 and {i.group for i in items} == {"1", "2"}
    labs = set(np.concatenate([i.labels for i in items]))
    assert "Walking,Straight,StairUp" in labs and "SittingDown,Straight,Flat" in labs
    g = np.linalg.norm(items[0].log.acc.values, axis=1).mean()
    assert g == pytest.approx(9.8, abs=0.5)  # g converted to m/s²
    tr = [i for i in items if i.group == "1"][:1]
    te = [i for i in items if i.group == "2"][:1]
    model = ev.train(tr, max_iterations=25)
    r = ev.evaluate(model, te)
    assert r["f_compensated"] == pytest.approx(0.797, abs=0.04)  # measured 0.797 (778 frames)
    assert r["f_uncompensated"] == pytest.approx(0.782, abs=0.04)


@pytest.mark.data(ilc_site())
def test_ilc_turn_truth_matches_gyro():
    from oil.motion.preprocess import preprocess
    from oil.motion.readers import read_ilc_trace

    files = [f for f in ev.ilc_trace_files(ilc_site()) if f.stat().st_size > 1000][:4]
    logs = [read_ilc_trace(f) for f in files]
    turns = [(lg, e) for lg in logs for e in ev.ilc_turns(lg)]
    assert turns
    for log, e in turns:
        p = preprocess(log)
        m = (p.t >= e.start_s - 0.5) & (p.t <= e.end_s + 0.5)
        gyro_deg = np.degrees(p.yaw[m].sum() / p.rate_hz)
        assert np.sign(gyro_deg) == np.sign(e.angle_deg)
        assert abs(gyro_deg - e.angle_deg) < 45
