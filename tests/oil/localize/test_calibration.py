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
