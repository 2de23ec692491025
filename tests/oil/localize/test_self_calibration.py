"""SelfCalibration: unsupervised, online linear RSSI calibration of an unseen device."""

import numpy as np
import pytest

from oil.fingerprint.database import FingerprintDB
from oil.fingerprint.estimators import EstimatorConfig
from oil.localize import HierarchicalLocalizer, NaiveBayesLocalizer
from oil.localize.self_calibration import SelfCalibration

N_SPACES, N_APS = 12, 16
APS = [f"ap{i}" for i in range(N_APS)]


def _means(rng) -> np.ndarray:
    """Per-space AP means on a line of spaces: each AP sits at one place, decays with distance."""
    ap_x = np.linspace(0, N_SPACES - 1, N_APS)
    d = np.abs(np.arange(N_SPACES)[:, None] - ap_x[None, :])
    return -35.0 - 9.0 * d + rng.normal(0, 1, (N_SPACES, N_APS))


def _db(means, rng, n=30) -> FingerprintDB:
    db = FingerprintDB()
    for s in range(N_SPACES):
        r = means[s][None, :] + rng.normal(0, 2, (n, N_APS))
        r[r < -95] = np.nan
        db.add_matrix(f"s{s}", r, APS)
        db.set_space_info(f"s{s}", position=(float(s), 0.0), building="0", floor="0")
    return db


def _device(means, rng, n, *, beta=1.0, alpha=0.0):
    """Scans of a device that reports ``(ref - alpha) / beta``: Eq. 4.4 maps it back."""
    truth = rng.integers(0, N_SPACES, n)
    ref = means[truth] + rng.normal(0, 2, (n, N_APS))
    ref[ref < -92] = np.nan
    return (ref - alpha) / beta, truth


def _thesis(db):
    est = EstimatorConfig(kind="kde", kernel_width=2.0)
    return NaiveBayesLocalizer("strength", estimator=est, min_evidence=-np.inf).fit(db)


def _hits(loc, scans, truth, cal=None) -> float:
    out = []
    cols = np.array([loc.ap_index_[a] for a in APS])
    for r, t in zip(scans, truth, strict=True):
        x = r if cal is None else cal.transform(r)
        h = np.flatnonzero(~np.isnan(x))
        res = loc.localize_indexed(cols[h], x[h])
        out.append(res.best == f"s{t}")
    return float(np.mean(out))


def test_online_offset_recovers_known_shift_and_helps() -> None:
    rng = np.random.default_rng(0)
    means = _means(rng)
    loc = _thesis(_db(means, rng))
    scans, _ = _device(means, rng, 300, alpha=9.0)  # reads 9 dB low
    sc = SelfCalibration(loc, ap_ids=APS)
    assert (sc.transform(scans[:2]) == scans[:2])[~np.isnan(scans[:2])].all()  # identity first
    sc.partial_fit(scans)
    assert sc.coef_ == 1.0
    assert sc.intercept_ == pytest.approx(9.0, abs=1.0)
    assert sc.n_scans_ == 300 and sc.n_pairs_ > 1000
    test, t_truth = _device(means, rng, 200, alpha=9.0)
    assert _hits(loc, test, t_truth, sc) > _hits(loc, test, t_truth) + 0.1


def test_slope_recovers_a_linear_transform() -> None:
    rng = np.random.default_rng(1)
    means = _means(rng)
    loc = _thesis(_db(means, rng))
    scans, _ = _device(means, rng, 400, beta=1.15, alpha=6.0)
    sc = SelfCalibration(loc, ap_ids=APS, slope=True).fit(scans)
    assert sc.coef_ == pytest.approx(1.15, abs=0.08)
    # the transform maps readings back onto the reference scale (within 1.5 dB at -60..-90)
    for ref in (-60.0, -75.0, -90.0):
        raw = (ref - 6.0) / 1.15
        assert float(sc.transform(raw)) == pytest.approx(ref, abs=1.5)


def test_causal_estimate_uses_only_earlier_scans() -> None:
    rng = np.random.default_rng(2)
    means = _means(rng)
    loc = _thesis(_db(means, rng))
    a, _ = _device(means, rng, 40, alpha=7.0)
    b, _ = _device(means, rng, 40, alpha=-7.0)
    one = SelfCalibration(loc, ap_ids=APS)
    two = SelfCalibration(loc, ap_ids=APS)
    res_one = [one.localize_and_update(r) for r in a]
    res_two = [two.localize_and_update(r) for r in a]
    assert [r.best for r in res_one] == [r.best for r in res_two]
    before = (one.coef_, one.intercept_)
    one.partial_fit(b)  # later scans move the estimate, never the earlier results
    assert (one.coef_, one.intercept_) != before
    assert one.to_dict()["n_scans"] == 80
    resumed = SelfCalibration.from_dict(two.to_dict(), loc, ap_ids=APS)
    assert (resumed.coef_, resumed.intercept_) == (two.coef_, two.intercept_)


def test_prior_and_exclusion() -> None:
    rng = np.random.default_rng(3)
    means = _means(rng)
    loc = _thesis(_db(means, rng))
    scans, _ = _device(means, rng, 3, alpha=9.0)
    weak = SelfCalibration(loc, ap_ids=APS, prior_pairs=1e6).partial_fit(scans)
    assert abs(weak.intercept_) < 0.1  # a strong prior keeps the identity
    # pairs further apart than max_difference (20 dB by default, §4.4.1) are left out
    scans, _ = _device(means, rng, 30, alpha=9.0)
    n = {
        d: SelfCalibration(loc, ap_ids=APS, max_difference=d).partial_fit(scans).n_pairs_
        for d in (0.0, 3.0, 20.0, 1e9)
    }
    assert n[0.0] == 0 < n[3.0] < n[20.0] <= n[1e9]
    assert SelfCalibration(loc, ap_ids=APS, max_difference=0.0).partial_fit(scans).intercept_ == 0


def test_works_with_oil_localizers_and_validates_input() -> None:
    rng = np.random.default_rng(4)
    means = _means(rng)
    loc = HierarchicalLocalizer(min_evidence=-np.inf).fit(_db(means, rng))
    scans, _ = _device(means, rng, 100, alpha=5.0)
    sc = SelfCalibration(loc, ap_ids=[*APS, "unknown-ap"])
    sc.partial_fit(np.c_[scans, np.full(len(scans), -50.0)])
    assert 2.0 < sc.intercept_ < 8.0
    assert sc.transform_scan({"ap0": -60.0}) == {"ap0": pytest.approx(-60.0 + sc.intercept_)}
    with pytest.raises(ValueError, match="columns"):
        sc.partial_fit(scans)  # 16 columns, 17 expected
    with pytest.raises(RuntimeError, match="fitted"):
        SelfCalibration(HierarchicalLocalizer()).partial_fit(scans)


def test_mapping_scans_match_matrix_rows() -> None:
    rng = np.random.default_rng(5)
    means = _means(rng)
    loc = _thesis(_db(means, rng))
    scans, _ = _device(means, rng, 60, alpha=6.0)
    rows = SelfCalibration(loc, ap_ids=APS)
    maps = SelfCalibration(loc)
    for r in scans:
        a = rows.localize_and_update(r)
        b = maps.localize_scan({APS[j]: float(r[j]) for j in np.flatnonzero(~np.isnan(r))})
        assert a.best == b.best
    assert maps.intercept_ == pytest.approx(rows.intercept_) and maps.intercept_ > 3.0


def test_identity_before_any_scan_and_the_estimate_in_to_dict() -> None:
    rng = np.random.default_rng(5)
    means = _means(rng)
    loc = _thesis(_db(means, rng, n=10))
    fresh = SelfCalibration(loc, ap_ids=APS)
    assert fresh.transform_scan({"ap0": -60.0, "ap3": -75.5}) == {"ap0": -60.0, "ap3": -75.5}
    scans, _ = _device(means, rng, 40, alpha=6.0)
    sc = SelfCalibration(loc, ap_ids=APS).partial_fit(scans)
    d = sc.to_dict()
    assert (d["beta"], d["alpha"], d["n_scans"]) == (sc.coef_, sc.intercept_, 40)
    assert d["alpha"] > 2.0  # the device reads 6 dB low: the offset is lifted
    beta, alpha = sc.coef_, sc.intercept_
    assert sc.transform_scan({"ap0": -60.0}) == {"ap0": pytest.approx(beta * -60.0 + alpha)}
    assert (sc.coef_, sc.intercept_) == (beta, alpha)  # mapping a scan keeps the estimate


def _resumed(stats, **params) -> SelfCalibration:
    """An estimate resumed from its five sufficient statistics (centred at -75 dBm)."""
    rng = np.random.default_rng(5)
    loc = _thesis(_db(_means(rng), rng, n=10))
    doc = {"stats": stats, "n_scans": 3}
    return SelfCalibration.from_dict(doc, loc, ap_ids=APS, slope=True, **params)


def test_slope_fit_by_hand() -> None:
    # Pairs (u = ref + 75, v = reading + 75) = (0, 0), (10, 10), (20, 20): the device reads
    # the reference scale, so the ridge towards the identity is exact at any prior weight.
    same = _resumed([3, 30, 30, 500, 500], prior_pairs=1.0, prior_spread=10.0)
    assert (same.coef_, same.intercept_) == (pytest.approx(1.0), pytest.approx(0.0, abs=1e-9))
    # (0, 0), (10, 5), (20, 10) without a prior: v = u / 2, beta = 2 is clipped to 1.3, and
    # the offset refitted at c = 1 / 1.3: d = (sv - su / 1.3) / n = -35 / 13, so
    # alpha = -75 - d * 1.3 - 1.3 * -75 = 26.
    clipped = _resumed([3, 30, 15, 500, 250], prior_pairs=0.0)
    assert clipped.coef_ == pytest.approx(1.3)
    assert clipped.intercept_ == pytest.approx(26.0)
    assert clipped.transform(np.array([-75.0])) == pytest.approx([-71.5])
    # No pairs and no prior (singular: identity), with bounds that exclude 1: beta = 1.1,
    # offset 0 around the centre: alpha = -75 - 1.1 * -75 = 7.5.
    empty = _resumed([0, 0, 0, 0, 0], prior_pairs=0.0, slope_bounds=(1.1, 1.3))
    assert (empty.coef_, empty.intercept_) == (pytest.approx(1.1), pytest.approx(7.5))


def test_fit_counts_the_localized_scans() -> None:
    rng = np.random.default_rng(6)
    means = _means(rng)
    loc = _thesis(_db(means, rng, n=10))
    scans, _ = _device(means, rng, 8, alpha=4.0)
    scans[[2, 5]] = np.nan  # two scans hear nothing: they cannot be localized
    sc = SelfCalibration(loc, ap_ids=APS).fit(scans)
    assert (sc.n_scans_, sc.n_localized_) == (8, 6)


def test_ridge_slope_and_refits_by_hand() -> None:
    # (0, 0), (10, 11), (20, 22) with prior_pairs 1, spread 10 (slope weight 100):
    # [[600, 30], [30, 4]] (c, d) = (650, 33): c = 1610 / 1500, d = 0.2, unclipped, so
    # beta = 150 / 161 and alpha = -75 - d / c + 75 beta = -855 / 161.
    ridge = _resumed([3, 30, 33, 500, 550], prior_pairs=1.0, prior_spread=10.0)
    assert ridge.coef_ == pytest.approx(150 / 161)
    assert ridge.intercept_ == pytest.approx(-855 / 161)
    # Nothing to fit (singular, no prior): the identity.
    none = _resumed([0, 0, 0, 0, 0], prior_pairs=0.0)
    assert (none.coef_, none.intercept_) == (1.0, 0.0)
    # One pair (10, 5), no prior: singular, so c = 1; bounds (1.1, 1.3) clip beta to 1.1 and
    # the offset is refitted on the pair: d = 5 - 10 / 1.1, alpha = -75 - d * 1.1 + 82.5 = 12.
    one = _resumed([1, 10, 5, 100, 50], prior_pairs=0.0, slope_bounds=(1.1, 1.3))
    assert (one.coef_, one.intercept_) == (pytest.approx(1.1), pytest.approx(12.0))


def test_resume_without_a_scan_count_and_weak_scans_teach_nothing() -> None:
    rng = np.random.default_rng(6)
    means = _means(rng)
    loc = _thesis(_db(means, rng, n=10))
    resumed = SelfCalibration.from_dict({"stats": [0, 0, 0, 0, 0]}, loc, ap_ids=APS)
    assert resumed.n_scans_ == 0
    # A localizer that calls every scan unknown (best space set, evidence too weak): no scan
    # is localized, so the estimate stays the identity.
    est = EstimatorConfig(kind="kde", kernel_width=2.0)
    doubtful = NaiveBayesLocalizer("strength", estimator=est, min_evidence=np.inf).fit(
        _db(means, rng, n=10)
    )
    scans, _ = _device(means, rng, 8, alpha=6.0)
    sc = SelfCalibration(doubtful, ap_ids=APS).fit(scans)
    assert (sc.n_localized_, sc.coef_, sc.intercept_) == (0, 1.0, 0.0)


def test_online_counts_and_the_prior_reach_the_localizer() -> None:
    rng = np.random.default_rng(6)
    means = _means(rng)
    loc = _thesis(_db(means, rng, n=10))
    scans, truth = _device(means, rng, 8, alpha=4.0)
    scans[[2, 5]] = np.nan
    sc = SelfCalibration(loc, ap_ids=APS).partial_fit(scans)
    assert (sc.n_scans_, sc.n_localized_) == (8, 6)
    other = f"s{(truth[0] + 6) % N_SPACES}"  # a space far from the scan's own
    res = SelfCalibration(loc, ap_ids=APS).localize_and_update(
        scans[0], prior=loc.prior_vector({other: 1.0})
    )
    assert res.best == other
