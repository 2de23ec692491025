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
    organic_binds,
    precision_recall,
    run_filter_stream,
)
from oil.eval.uji import UJIData
from oil.organic.bind_filter import BindFilter


def test_precision_recall_definition():
    rej = np.array([True, True, False, False])
    err = np.array([True, False, True, False])
    assert precision_recall(rej, err) == (0.5, 0.5)
    p, r = precision_recall(np.zeros(2, bool), np.array([True, False]))
    assert np.isnan(p) and r == 0.0


def _tagged_uji(spaces=(3, 3, 3, 2, 2, 1), scans=4) -> UJIData:
    """Binds on one floor, ``spaces[k]`` binds (users) in space k, ``scans`` each; bind j is
    the only one to hear AP j, so every scan names its bind."""
    rows = [(k, u) for k, n in enumerate(spaces) for u in range(n)]
    n = len(rows) * scans
    rssi = np.full((n, len(rows)), np.nan)
    rssi[np.arange(n), np.repeat(np.arange(len(rows)), scans)] = -50.0
    sp, us = (np.repeat([r[i] for r in rows], scans) for i in (0, 1))
    z = np.zeros(n, dtype=np.int64)
    return UJIData(
        rssi,
        tuple(f"WAP{j:03d}" for j in range(len(rows))),
        sp * 5.0,
        z * 1.0,
        z,
        z,
        sp,
        z + 1,
        us,
        z,
        np.arange(n),
    )


def test_whole_binds_held_out_never_reach_the_stream():
    # Fig. 3-8 with held_out="binds" tests each scan against a fingerprint holding its own
    # bind; "whole" holds out whole binds: none in a fingerprint or the stream, at any p_e
    uji = _tagged_uji()
    own = organic_binds(uji)

    def heard(x):
        return set(np.flatnonzero(~np.isnan(x).all(0)).tolist())

    assert heard(own.test_rssi) <= heard(own.train_rssi)  # the old protocol's bias
    data = organic_binds(uji, seed=1, held_out="whole", held_out_fraction=0.3)
    test_binds = heard(data.test_rssi)
    stream_binds = set(np.flatnonzero((data.vectors > -100).any(0)).tolist())
    assert len(test_binds) == 4 and data.n_binds == 14 - 4  # round(0.3 * 14) binds out
    assert not test_binds & stream_binds and not test_binds & heard(data.train_rssi)
    assert len(data.test_rssi) == 4 * 4  # all scans of the held-out binds
    assert set(data.test_space.tolist()) <= set(data.space.tolist())  # none a space's last
    assert 5 in data.space.tolist()  # the one-bind space keeps its bind
    kept = np.isin(np.arange(len(own.vectors)), sorted(stream_binds))
    np.testing.assert_array_equal(data.vectors, own.vectors[kept])  # same even-scan vectors
    again = organic_binds(uji, seed=1, held_out="whole", held_out_fraction=0.3)
    np.testing.assert_array_equal(again.test_rssi, data.test_rssi)
    for pe in (0.0, 1.0):  # p_e makes stream binds erroneous, never a held-out one
        st = make_stream(data, pe, "building", np.random.default_rng([1, int(pe * 1000)]))
        assert len(st.erroneous) == data.n_binds and st.erroneous.all() == (pe == 1.0)
        assert not test_binds & heard(data.train_rssi[st.erroneous[data.train_bind]])
    other = organic_binds(uji, seed=2, held_out="whole", held_out_fraction=0.3)
    assert heard(other.test_rssi) != test_binds
    with pytest.raises(ValueError, match="held_out"):
        organic_binds(uji, held_out="fresh")
    with pytest.raises(ValueError, match="held_out_fraction"):
        organic_binds(uji, held_out="whole", held_out_fraction=1.0)


def test_tiny_simulated_eval_via_cli(tmp_path):
    from cli.eval import organic as eval_organic

    out = tmp_path / "r.json"
    res = CliRunner().invoke(
        eval_organic,
        [
            "sim",
            "--max-binds",
            "60",
            "--p-errors",
            "0.5",
            "--n-test",
            "40",
            "--d-star",
            "12",
            "--prompting-runs",
            "1",
            "--grid",
            "8",
            "--relabel",
            "--json",
            str(out),
            "--png",
            str(tmp_path),
        ],
    )
    assert res.exit_code == 0, res.output
    r = json.loads(out.read_text())
    # seeded: 60 binds, 6 of them erroneous; 40 test scans (one scan = 0.025)
    contrast, thesis = r["filters"]["contrast_m3"], r["filters"]["thesis_d12"]
    assert (contrast["n_erroneous"], contrast["n_rejected"]) == (6, 5)
    assert (r["precision"], r["recall"]) == (1.0, pytest.approx(5 / 6))
    assert (contrast["precision"], contrast["recall"]) == (1.0, pytest.approx(5 / 6))
    assert (thesis["n_rejected"], thesis["precision"], thesis["recall"]) == (4, 0.75, 0.5)
    assert r["accuracy_no_filter"] == {"0.5": pytest.approx(0.3, abs=0.05)}
    assert r["accuracy_filter"] == {"0.5": pytest.approx(0.375, abs=0.05)}
    assert r["accuracy_oracle"] == {"0.5": pytest.approx(0.475, abs=0.05)}
    prompts = r["prompts_to_80pct_coverage"]
    assert prompts == pytest.approx(
        {"periodic": 101, "inverse_coverage": 128, "voronoi_passive": 114, "voronoi_active": 68},
        rel=0.15,
    )
    assert min(prompts, key=prompts.get) == "voronoi_active"  # Fig. 3-6: active prompts fewest
    assert r["accuracy"][0]["accuracy_relabel"] == pytest.approx(0.35, abs=0.05)
    assert (tmp_path / "fig3-8_sim_building.png").exists()


def test_cli_rejects_bad_input(tmp_path):
    from cli.eval import organic as eval_organic

    res = CliRunner().invoke(
        eval_organic, ["uji", str(tmp_path / "none.csv"), "--json", str(tmp_path / "x.json")]
    )
    assert res.exit_code != 0 and "no such file" in res.output
    assert "Traceback" not in res.output


needs_uji = pytest.mark.data(uji_training())


@needs_uji
def test_tiny_uji_stream():
    data = load_uji_binds(uji_training(), max_binds=250, seed=0)
    assert data.n_binds == 250
    st = make_stream(data, 0.3, "floor", np.random.default_rng(0))
    # floor model: the wrong space is on the same floor
    wrong = np.flatnonzero(st.erroneous)
    assert len(wrong) and np.all(
        data.space_floor[st.claimed[wrong]] == data.space_floor[data.space[wrong]]
    )
    comp = filter_comparison(
        data,
        0.3,
        "building",
        {"thesis": BindFilter(15), "contrast": BindFilter(method="contrast")},
        n_checkpoints=4,
    )
    assert len(comp["thesis"]["curve"]) == 4
    # measured (65 erroneous binds of 250): contrast recall 0.754 at precision 0.70, thesis
    # (d* 15) recall 0.569 at precision 0.925; bands of about 4 binds
    assert comp["contrast"]["n_erroneous"] == comp["thesis"]["n_erroneous"] == 65
    assert comp["contrast"]["recall"] == pytest.approx(0.754, abs=0.06)
    assert comp["contrast"]["precision"] == pytest.approx(0.70, abs=0.06)
    assert comp["thesis"]["recall"] == pytest.approx(0.569, abs=0.06)
    assert comp["thesis"]["precision"] == pytest.approx(0.925, abs=0.05)
    res = run_filter_stream(data, st, None)
    assert res["accepted"].all()
    acc = accuracy_sweep(data, [0.0], "building", BindFilter(method="contrast"), n_test=60)
    # no error injected: the filter can only lose accuracy (0.767 -> 0.733 of 60 scans)
    assert acc[0]["accuracy_oracle"] == acc[0]["accuracy_no_filter"]
    assert acc[0]["accuracy_no_filter"] == pytest.approx(0.767, abs=0.05)
    assert acc[0]["accuracy_filter"] == pytest.approx(0.733, abs=0.05)


def test_sim_organic_cli(tmp_path):
    from cli.sim import sim_organic

    out = tmp_path / "s.json"
    res = CliRunner().invoke(
        sim_organic,
        [
            "--floors",
            "1",
            "--rooms-per-side",
            "3",
            "--users",
            "6",
            "--steps",
            "30",
            "--json",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    r = json.loads(out.read_text())
    assert (r["binds"], r["erroneous"], r["rejected"]) == (15, 2, 0)  # seeded
    assert r["coverage"] == {"F1": pytest.approx(0.45)}
    out2 = tmp_path / "p.json"
    res = CliRunner().invoke(
        sim_organic,
        ["--prompting", "--runs", "1", "--grid", "6", "--json", str(out2), "--png", str(tmp_path)],
    )
    assert res.exit_code == 0, res.output
    assert set(json.loads(out2.read_text())["prompts_to_80pct_coverage"]) == {
        "periodic",
        "inverse_coverage",
        "voronoi_passive",
        "voronoi_active",
    }
    assert (tmp_path / "fig3-6_prompting.png").exists()


@needs_uji
def test_tune_threshold_cli_on_uji(tmp_path):
    from cli.organic import organic

    out = tmp_path / "t.json"
    res = CliRunner().invoke(
        organic, ["tune-threshold", "--data", str(uji_training()), "--json", str(out)]
    )
    assert res.exit_code == 0, res.output
    r = json.loads(out.read_text())
    # measured 15.54 and 17.98 dB (992 same-space pairs, KDE); the thesis: 12 and 15 dB
    assert r["d_star_equal_priors"] == pytest.approx(15.5, abs=0.8)
    assert r["d_star_90pct_correct"] == pytest.approx(18.0, abs=0.9)
    assert r["n_same_pairs"] == 992
