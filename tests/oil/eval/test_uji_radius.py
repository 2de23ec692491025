"""The uncertainty radius fitted out of fold on training data, and its coverage."""

import numpy as np
import pytest

from oil.eval.uji import evaluate, load_uji
from oil.eval.uji_data import UJIData
from oil.eval.uji_radius import device_scale_coverage, fit_radius_cv, out_of_fold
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
    assert set(r) == {"n", "default", "cv", "floor_reliability", "device_scale"}
    assert set(r["device_scale"]) == {"binds", "scans"}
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


class _Res:
    """A result whose radius is fixed (what device_scale_coverage reads)."""

    def __init__(self, r68: float) -> None:
        self.r68 = r68

    def radius(self, level: float) -> float:
        return self.r68 if level == 0.68 else 3 * self.r68


def _stream(n_visits: int, per_visit: int, err: float, r68: float):
    """One device (user 1, phone 2): ``n_visits`` visits of distinct spaces, ``per_visit``
    scans each, every error ``err`` m from the truth and every radius ``r68``."""
    n = n_visits * per_visit
    base = UJIData.example()
    space = np.repeat(np.arange(n_visits), per_visit)
    d = UJIData(
        rssi=np.full((n, 1), -60.0),
        ap_ids=base.ap_ids[:1],
        x=np.zeros(n),
        y=np.zeros(n),
        floor=np.zeros(n, int),
        building=np.zeros(n, int),
        space=space,
        relpos=np.ones(n, int),
        user=np.ones(n, int),
        phone=np.full(n, 2),
        timestamp=np.arange(n),
    )
    pred = {"xy": np.c_[np.full(n, err), np.zeros(n)], "results": [_Res(r68)] * n}
    return d, pred


def test_a_device_that_errs_more_than_its_radius_learns_a_wider_one():
    d, pred = _stream(n_visits=12, per_visit=3, err=8.0, r68=4.0)
    out = device_scale_coverage(d, pred, ks=(5, 10), prior_binds=0.0)
    for k, visits_left in ((5, 7), (10, 2)):
        block = out[str(k)]
        assert block["devices"] == 1 and block["n"] == 3 * visits_left
        assert block["before"]["inside_68"] == 0.0 and block["after"]["inside_68"] == 1.0
    scans = device_scale_coverage(d, pred, ks=(5,), mode="scans")["5"]
    assert scans["n"] == 36 - 5  # every scan after the first five
    # with the default shrinkage, 5 binds move it 5 / 10 of the way (in log(1 + r))
    half = device_scale_coverage(d, pred, ks=(5,))["5"]
    assert half["after"]["inside_68"] == 0.0 and half["after"]["inside_95"] == 1.0
