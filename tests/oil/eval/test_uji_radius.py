"""The uncertainty radius fitted out of fold on training data, and its coverage."""

import numpy as np
import pytest

from oil.eval.uji import evaluate, load_uji
from oil.eval.uji_radius import fit_radius_cv, out_of_fold
from oil.localize.uncertainty import FINGERPRINT_FEATURES, HYBRID_FEATURES
from tests.oil.eval.test_uji import _synthetic_rows, _write


def test_out_of_fold_holds_out_whole_phones(tmp_path):
    d = load_uji(_write(tmp_path / "t.csv", _synthetic_rows(np.random.default_rng(0))))
    res, err = out_of_fold(d, "hierarchical", folds=2, max_scans=30)
    # two phones, at most 30 scans of each held out, every one placed from the other phone
    assert len(res) == err.size == 60
    assert np.isfinite(err).all() and err.mean() < 5.0  # same spaces, other phone: close
    m = fit_radius_cv(d, "oil", folds=2, max_scans=30)
    assert m.features == HYBRID_FEATURES and sorted(m.coef) == [0.68, 0.95]


def test_evaluate_reports_default_and_cross_validated_coverage(tmp_path):
    d = load_uji(_write(tmp_path / "t.csv", _synthetic_rows(np.random.default_rng(1))))
    train, test = d.subset(np.arange(0, len(d), 2)), d.subset(np.arange(1, len(d), 2))
    out = evaluate(train, test, method="hierarchical", radius_folds=2)
    r = out["radius"]
    assert r["n"] == len(test)
    assert set(r) == {"n", "default", "cv", "floor_reliability"}
    rel = r["floor_reliability"]
    assert sum(row["n"] for row in rel) == len(test)
    assert all(row["bin"][0] <= row["mean_probability"] <= row["bin"][1] for row in rel)
    assert r["cv"]["model"]["features"] == list(FINGERPRINT_FEATURES)
    for block in (r["default"], r["cv"]):
        assert 0.0 <= block["inside_68"] <= block["inside_95"] <= 1.0
        assert block["median_radius_68_m"] < block["median_radius_95_m"]
    assert "cv" not in evaluate(train, test, method="hierarchical")["radius"]


def test_coverage_is_reported_per_test_phone(tmp_path):
    d = load_uji(_write(tmp_path / "t.csv", _synthetic_rows(np.random.default_rng(3))))
    train, test = d.subset(np.arange(0, len(d), 2)), d.subset(np.arange(1, len(d), 2))
    r = evaluate(train, test, method="hierarchical")["radius"]["default"]
    by = r["by_phone"]
    assert set(by) == {"11", "22"} and sum(v["n"] for v in by.values()) == len(test)
    n = sum(v["n"] for v in by.values())
    for key in ("inside_68", "inside_95"):  # the split's coverage is their scan-weighted mean
        assert sum(v["n"] * v[key] for v in by.values()) / n == pytest.approx(r[key])
