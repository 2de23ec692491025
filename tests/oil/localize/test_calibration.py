import numpy as np
import pytest

from oil.localize.calibration import (
    DeviceCalibration,
    LinearCalibration,
    fit_linear_calibration,
    fit_pairwise,
    location_means,
)


def test_recovers_known_linear_transform() -> None:
    rng = np.random.default_rng(1)
    a = rng.uniform(-95, -30, 400)
    b = 0.8 * a - 12.0 + rng.normal(0, 0.5, a.size)
    cal = fit_linear_calibration(a, b)
    assert cal.beta == pytest.approx(0.8, abs=0.01)
    assert cal.alpha == pytest.approx(-12.0, abs=0.6)
    assert cal.residual_db < 1.0


def test_pairs_differing_by_more_than_20_db_are_excluded() -> None:
    a = np.linspace(-90, -30, 50)
    b = a + 3.0
    b_out = b.copy()
    b_out[::10] += 40  # gross outliers (> 20 dB apart)
    cal = fit_linear_calibration(a, b_out)
    assert cal.n_pairs == 45
    assert cal.beta == pytest.approx(1.0) and cal.alpha == pytest.approx(3.0)
    assert fit_linear_calibration(a, b_out, max_difference=1e9).n_pairs == 50


def test_degenerate_fits() -> None:
    assert fit_linear_calibration(np.array([np.nan]), np.array([-50.0])) == LinearCalibration()
    off = fit_linear_calibration(np.array([-50.0, -50.0]), np.array([-45.0, -47.0]))
    assert off.beta == 1.0 and off.alpha == pytest.approx(4.0)
    inv = LinearCalibration(2.0, 4.0).inverse()
    assert inv.apply(LinearCalibration(2.0, 4.0).apply(-60.0)) == pytest.approx(-60.0)


def _scans(rng, means, transform, n_per_loc=4):
    rows, locs = [], []
    for loc, m in enumerate(means):
        for _ in range(n_per_loc):
            r = transform(m + rng.normal(0, 1.0, m.size))
            r[rng.random(m.size) < 0.2] = np.nan
            rows.append(r)
            locs.append(loc)
    return np.array(rows), np.array(locs)


def test_pairwise_and_per_model_calibration() -> None:
    rng = np.random.default_rng(2)
    means = rng.uniform(-90, -40, (12, 30))
    ra, la = _scans(rng, means, lambda x: x)
    rb, lb = _scans(rng, means, lambda x: 0.9 * x - 8)
    rc, lc = _scans(rng, means[6:], lambda x: 1.1 * x + 5)  # overlaps half the locations
    cal = fit_pairwise(rb, lb, ra, la)  # B -> A
    assert cal.beta == pytest.approx(1 / 0.9, rel=0.03)
    assert cal.alpha == pytest.approx(8 / 0.9, abs=1.5)
    rssi = np.vstack([ra, rb, rc])
    loc = np.concatenate([la, lb, lc + 6])
    model = np.array(["A"] * len(ra) + ["B"] * len(rb) + ["C"] * len(rc))
    dc = DeviceCalibration(reference="A", slope=True).fit(rssi, loc, model)
    assert dc.reference_ == "A" and set(dc.transforms_) == {"A", "B", "C"}
    x = np.array([-80.0, -50.0])
    assert dc.transform(0.9 * x - 8, "B") == pytest.approx(x, abs=1.0)
    assert dc.transform(1.1 * x + 5, "C") == pytest.approx(x, abs=1.0)
    assert dc.transform(x, "unknown-phone") == pytest.approx(x)
    again = DeviceCalibration.from_dict(dc.to_dict())
    assert again.transform_scan({"ap": -60.0}, "B") == pytest.approx(
        dc.transform_scan({"ap": -60.0}, "B")
    )


def test_location_means() -> None:
    r = np.array([[-50.0, np.nan], [-60.0, -70.0], [-40.0, np.nan]])
    m = location_means(r, np.array([0, 0, 1]))
    assert m[0, 0] == -55.0 and m[0, 1] == -70.0 and m[1, 0] == -40.0 and np.isnan(m[1, 1])


def test_offset_only_per_model_calibration() -> None:
    rng = np.random.default_rng(3)
    means = rng.uniform(-90, -40, (10, 25))
    ra, la = _scans(rng, means, lambda x: x)
    rb, lb = _scans(rng, means, lambda x: x - 7)
    dc = DeviceCalibration().fit(
        np.vstack([ra, rb]), np.concatenate([la, lb]), np.array(["A"] * 40 + ["B"] * 40)
    )
    assert dc.transforms_["B"].beta == 1.0
    assert dc.transforms_["B"].alpha == pytest.approx(7.0, abs=0.5)
    assert (
        fit_linear_calibration(
            np.array([-80.0, -50.0]), np.array([-70.0, -45.0]), slope=False
        ).alpha
        == 7.5
    )


def test_fit_pairwise_honours_max_difference_and_empty_devices() -> None:
    # B reads 5 dB above A at locations 0-2; at location 3, 18 dB above (a bad pair)
    a = np.array([[-70.0], [-60.0], [-50.0], [-80.0]])
    b = np.array([[-65.0], [-55.0], [-45.0], [-62.0]])
    loc = np.arange(4)
    cal = fit_pairwise(a, loc, b, loc, max_difference=10.0)
    assert (cal.alpha, cal.beta, cal.n_pairs) == (pytest.approx(5.0), pytest.approx(1.0), 3)
    assert fit_pairwise(a, loc, b, loc).n_pairs == 4  # within the default 20 dB
    none = np.empty((0, 1))
    for cal in (fit_pairwise(a, loc, none, loc[:0]), fit_pairwise(none, loc[:0], b, loc)):
        assert (cal.alpha, cal.beta, cal.n_pairs) == (0.0, 1.0, 0)  # no pairs: identity


def test_device_calibration_excludes_pairs_beyond_max_difference() -> None:
    # b reads 6 dB below a everywhere: a 5 dB limit excludes every pair (identity)
    loc = np.repeat(np.arange(30), 2)
    model = np.tile(np.array(["a", "b"]), 30)
    rssi = np.linspace(-90, -40, 30)[loc][:, None] - 6.0 * (model == "b")[:, None]
    near = DeviceCalibration(reference="a", min_pairs=5).fit(rssi, loc, model)
    assert near.transforms_["b"].alpha == pytest.approx(6.0)
    tight = DeviceCalibration(reference="a", min_pairs=5, max_difference=5.0)
    assert tight.fit(rssi, loc, model).transforms_["b"].alpha == 0.0


def test_fit_to_fingerprints_maps_each_model_onto_the_pooled_scale() -> None:
    from oil.localize.calibration import fit_to_fingerprints

    # 25 locations, one AP: a reads -60, b -66, the fingerprints pool both (mean -63)
    ones = np.ones((25, 1))
    models = {"a": (-60.0 * ones, ones), "b": (-66.0 * ones, ones)}
    pool = (-126.0 * ones, 2 * ones)
    cal = fit_to_fingerprints(*pool, models)
    got = {m: (t.alpha, t.beta, t.n_pairs) for m, t in cal.transforms_.items()}
    assert got == {"a": (-3.0, 1.0, 25), "b": (3.0, 1.0, 25)}
    tight = fit_to_fingerprints(*pool, models, max_difference=2.5)  # 3 dB apart: excluded
    assert tight.transforms_ == {} and tight.pairs_ == {"a": 0, "b": 0}


def test_device_calibration_counts_only_co_located_pairs() -> None:
    # Model a (the reference) at locations 0-29, b at 20-59 and 6 dB lower: they share 10
    # (location, AP) pairs, fewer than min_pairs = 20, however many each has alone. With
    # 25 shared locations (b at 5-44) b is calibrated, +6 dB.
    rng = np.random.default_rng(2)
    truth = rng.uniform(-90, -40, (60, 1))
    for b_from, calibrated in ((20, False), (5, True)):
        loc = np.r_[np.arange(30), np.arange(b_from, b_from + 40)]
        model = np.array(["a"] * 30 + ["b"] * 40)
        rssi = truth[loc] - 6.0 * (model == "b")[:, None]
        cal = DeviceCalibration(reference="a", min_pairs=20).fit(rssi, loc, model)
        assert cal.uncalibrated_ == ([] if calibrated else ["b"])
        assert ("b" in cal.transforms_) is calibrated
        if calibrated:
            assert cal.transforms_["b"].alpha == pytest.approx(6.0)
            assert cal.transforms_["b"].n_pairs == 25


def test_device_calibration_round_trips_through_its_document() -> None:
    loc = np.repeat(np.arange(30), 2)
    model = np.tile(np.array(["a", "b"]), 30)
    rssi = np.random.default_rng(4).uniform(-90, -40, (30, 3))[loc] - 6.0 * (model == "b")[:, None]
    cal = DeviceCalibration(reference="a").fit(rssi, loc, model)
    doc = cal.to_dict()
    assert doc["transforms"]["b"] == {"beta": 1.0, "alpha": pytest.approx(6.0), "n_pairs": 90}
    back = DeviceCalibration.from_dict(doc)
    assert (back.reference_, back.uncalibrated_, back.slope) == ("a", [], False)
    b = back.transforms_["b"]
    assert (b.beta, b.alpha, b.n_pairs) == (1.0, cal.transforms_["b"].alpha, 90)


def test_slope_needs_min_pairs() -> None:
    # t = 2 s + 3 on 5 pairs: below min_pairs = 10 only the offset is fitted (mean of t - s).
    s = np.array([-80.0, -70.0, -60.0, -50.0, -40.0])
    cal = fit_linear_calibration(s, 2 * s + 3, min_pairs=10, max_difference=np.inf)
    assert (cal.beta, cal.alpha) == (1.0, pytest.approx(float(np.mean(s + 3))))
    full = fit_linear_calibration(s, 2 * s + 3, min_pairs=5, max_difference=np.inf)
    assert (full.beta, full.alpha) == (pytest.approx(2.0), pytest.approx(3.0))


def test_inverse_unknown_models_and_the_slope_flag() -> None:
    inv = LinearCalibration(2.0, 4.0, 7).inverse()  # r = 2 s + 4  <=>  s = r / 2 - 2
    assert (inv.beta, inv.alpha, inv.n_pairs) == (0.5, -2.0, 7)
    with pytest.raises(RuntimeError, match="^DeviceCalibration is not fitted$"):
        DeviceCalibration().transform(np.array([-50.0]), "a")
    loc = np.repeat(np.arange(30), 2)
    model = np.tile(np.array(["a", "b"]), 30)
    rssi = np.random.default_rng(4).uniform(-90, -40, (30, 3))[loc] - 6.0 * (model == "b")[:, None]
    cal = DeviceCalibration(reference="a", slope=True).fit(rssi, loc, model)
    assert cal.transform_scan({"x": -50.0}, "never-seen") == {"x": -50.0}
    back = DeviceCalibration.from_dict(cal.to_dict())
    assert back.slope is True
    assert location_means(rssi, loc).shape == (30, 3)  # one row per location code 0..29
