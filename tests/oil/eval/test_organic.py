import json

import numpy as np
import pytest
from click.testing import CliRunner

from oil.datasets import uji_training
from oil.eval.organic import (
    accuracy_sweep,
    filter_comparison,
    load_uji_binds,
    make_stream,
    precision_recall,
    run_filter_stream,
)
from oil.organic.bind_filter import BindFilter


def test_precision_recall_definition():
    rej = np.array([True, True, False, False])
    err = np.array([True, False, True, False])
    assert precision_recall(rej, err) == (0.5, 0.5)
    p, r = precision_recall(np.zeros(2, bool), np.array([True, False]))
    assert np.isnan(p) and r == 0.0


def test_tiny_simulated_eval_via_cli(tmp_path):
    from cli.organic import eval_organic

    out = tmp_path / "r.json"
    res = CliRunner().invoke(eval_organic, [
        "--data", "sim", "--max-binds", "60", "--p-errors", "0.5", "--n-test", "40", "--d-star", "12",
        "--prompting-runs", "1", "--grid", "8", "--relabel",
        "--json", str(out), "--png", str(tmp_path),
    ])
    assert res.exit_code == 0, res.output
    r = json.loads(out.read_text())
    for k in ("precision", "recall", "accuracy_no_filter", "accuracy_filter", "accuracy_oracle",
              "prompts_to_80pct_coverage"):
        assert k in r
    assert set(r["accuracy_oracle"]) == {"0.5"}
    assert "accuracy_relabel" in r["accuracy"][0]
    assert (tmp_path / "fig3-8_sim_building.png").exists()


def test_cli_rejects_bad_input(tmp_path):
    from cli.organic import eval_organic

    res = CliRunner().invoke(eval_organic, ["--data", str(tmp_path / "none.csv"),
                                            "--json", str(tmp_path / "x.json")])
    assert res.exit_code != 0 and "no such file" in res.output
    assert "Traceback" not in res.output


needs_uji = pytest.mark.skipif(not uji_training().exists(),
                               reason=f"UJIIndoorLoc not found at {uji_training()}")


@needs_uji
@pytest.mark.data
def test_tiny_uji_stream():
    data = load_uji_binds(uji_training(), max_binds=250, seed=0)
    assert data.n_binds == 250
    st = make_stream(data, 0.3, "floor", np.random.default_rng(0))
    # floor model: the wrong space is on the same floor
    wrong = np.flatnonzero(st.erroneous)
    assert len(wrong) and np.all(data.space_floor[st.claimed[wrong]] ==
                                 data.space_floor[data.space[wrong]])
    comp = filter_comparison(data, 0.3, "building",
                             {"thesis": BindFilter(15), "contrast": BindFilter(method="contrast")},
                             n_checkpoints=4)
    assert len(comp["thesis"]["curve"]) == 4
    assert comp["contrast"]["recall"] > 0.3
    res = run_filter_stream(data, st, None)
    assert res["accepted"].all()
    acc = accuracy_sweep(data, [0.0], "building", BindFilter(method="contrast"), n_test=60)
    assert 0 < acc[0]["accuracy_oracle"] <= 1


def test_sim_organic_cli(tmp_path):
    from cli.organic import sim_organic

    out = tmp_path / "s.json"
    res = CliRunner().invoke(sim_organic, ["--floors", "1", "--rooms-per-side", "3", "--users",
                                           "6", "--steps", "30", "--json", str(out)])
    assert res.exit_code == 0, res.output
    r = json.loads(out.read_text())
    assert r["binds"] >= r["erroneous"] >= 0 and "coverage" in r
    out2 = tmp_path / "p.json"
    res = CliRunner().invoke(sim_organic, ["--prompting", "--runs", "1", "--grid", "6",
                                           "--json", str(out2), "--png", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert set(json.loads(out2.read_text())["prompts_to_80pct_coverage"]) == {
        "periodic", "inverse_coverage", "voronoi_passive", "voronoi_active"}
    assert (tmp_path / "fig3-6_prompting.png").exists()


@needs_uji
@pytest.mark.data
def test_tune_threshold_cli_on_uji(tmp_path):
    from cli.organic import organic

    out = tmp_path / "t.json"
    res = CliRunner().invoke(organic, ["tune-threshold", "--data", str(uji_training()),
                                       "--json", str(out)])
    assert res.exit_code == 0, res.output
    r = json.loads(out.read_text())
    assert 5 < r["d_star_equal_priors"] < r["d_star_90pct_correct"] < 30
