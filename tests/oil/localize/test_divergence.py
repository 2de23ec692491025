import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from oil.localize.divergence import bernoulli_kl, detection_rates, device_divergence

prob = st.floats(0.01, 0.99)


@given(p=prob, q=prob)
def test_kl_is_nonnegative_and_zero_only_for_equal(p: float, q: float) -> None:
    d = float(bernoulli_kl(p, q))
    assert d >= -1e-12
    assert float(bernoulli_kl(p, p)) == pytest.approx(0.0, abs=1e-12)
    if abs(p - q) > 1e-3:
        assert d > 0


def test_kl_hand_value_and_asymmetry() -> None:
    # Eq. 4.5: 0.9 log(0.9/0.5) + 0.1 log(0.1/0.5)
    assert float(bernoulli_kl(0.9, 0.5)) == pytest.approx(0.9 * np.log(1.8) + 0.1 * np.log(0.2))
    assert float(bernoulli_kl(0.9, 0.5)) != pytest.approx(float(bernoulli_kl(0.5, 0.9)))
    assert float(bernoulli_kl(1.0, 0.5)) == pytest.approx(np.log(2))  # 0 log 0 = 0


def test_device_divergence_sums_locations_and_aps() -> None:
    ps = np.array([[0.9, 0.2], [0.5, 0.5]])
    pt = np.array([[0.5, 0.2], [0.1, 0.5]])
    total = device_divergence(ps, pt)
    assert total == pytest.approx(float(bernoulli_kl(0.9, 0.5) + bernoulli_kl(0.5, 0.1)))
    assert device_divergence(ps, pt, locations=[0]) == pytest.approx(float(bernoulli_kl(0.9, 0.5)))
    assert device_divergence(ps, ps) == pytest.approx(0.0)


def test_detection_rates_are_smoothed() -> None:
    r = np.array([[-50.0, np.nan], [-60.0, np.nan], [np.nan, -70.0]])
    p = detection_rates(r, np.array([0, 0, 1]), 2)
    assert p[0, 0] == pytest.approx(2.5 / 3) and p[0, 1] == pytest.approx(0.5 / 3)
    assert np.all((p > 0) & (p < 1))


def test_detection_rates_use_the_weight_and_prior() -> None:
    # Eq. 2.5 m-estimate: (heard + weight * prior) / (scans + weight)
    r = np.array([[-50.0, np.nan], [-60.0, -75.0], [np.nan, -70.0]])
    p = detection_rates(r, np.array([0, 0, 1]), 3, weight=2.0, prior=0.2)
    want = [[2.4 / 4, 1.4 / 4], [0.4 / 3, 1.4 / 3], [0.4 / 2, 0.4 / 2]]
    np.testing.assert_allclose(p, want)
