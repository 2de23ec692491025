import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oil.fingerprint.estimators import (
    EstimatorConfig,
    RSSIGrid,
    estimate_pmf,
    gaussian_pmf,
    histogram_pmf,
    kde_pmf,
    m_estimate,
)

GRID = RSSIGrid(-110, 0)


def _counts(readings: list[int]) -> np.ndarray:
    return np.bincount(GRID.index(np.array(readings)), minlength=GRID.n_bins)[None, :]


def test_grid_covers_phones_range() -> None:
    assert GRID.n_bins == 111
    assert GRID.index(-110)[()] == 0 and GRID.index(0)[()] == 110
    assert GRID.index(-130)[()] == 0 and GRID.index(5)[()] == 110  # clipped
    with pytest.raises(ValueError):
        RSSIGrid(0, -10)


@settings(max_examples=40, deadline=None)
@given(
    readings=st.lists(st.integers(-110, 0), min_size=1, max_size=30),
    kind=st.sampled_from(["hist", "gauss", "kde"]),
    width=st.floats(0.0, 10.0),
    m=st.one_of(st.none(), st.floats(0.0, 500.0)),
)
def test_every_estimator_is_a_normalised_pmf(readings, kind, width, m) -> None:
    p = estimate_pmf(_counts(readings), EstimatorConfig(kind=kind, kernel_width=width, m_weight=m))
    assert p.shape == (1, GRID.n_bins)
    assert np.all(p >= 0)
    assert p.sum() == pytest.approx(1.0)


def test_m_estimate_default_weight_is_number_of_bins() -> None:
    assert EstimatorConfig().phi == 111
    assert EstimatorConfig(grid=RSSIGrid(-94, -25)).phi == 70  # the thesis's m = 70


def test_m_estimate_limits() -> None:
    c = _counts([-60, -60, -61, -70])
    ml = histogram_pmf(c)
    # weight -> 0 gives the maximum-likelihood (raw) estimate
    assert np.allclose(estimate_pmf(c, EstimatorConfig(kind="hist", m_weight=0.0)), ml)
    assert np.allclose(estimate_pmf(c, EstimatorConfig(kind="hist", m_weight=1e-9)), ml, atol=1e-8)
    # weight -> inf gives the uniform prior
    uni = np.full((1, GRID.n_bins), 1 / GRID.n_bins)
    assert np.allclose(estimate_pmf(c, EstimatorConfig(kind="hist", m_weight=np.inf)), uni)
    assert np.allclose(
        estimate_pmf(c, EstimatorConfig(kind="hist", m_weight=1e12)), uni, atol=1e-10
    )
    # Eq. 2.5 by hand: N = 4, Phi = 111 -> p(-60) = (4 * 0.5 + 111 / 111) / 115
    p = estimate_pmf(c, EstimatorConfig(kind="hist"))
    assert p[0, GRID.index(-60)] == pytest.approx((4 * 0.5 + 1) / 115)


def test_m_estimate_no_readings_is_prior() -> None:
    p = m_estimate(np.zeros((2, 5)), np.zeros(2), 3.0)
    assert np.allclose(p, 0.2)


def test_kde_width_zero_is_histogram_and_widens() -> None:
    c = _counts([-60] * 5)
    assert np.allclose(kde_pmf(c, 0.0), histogram_pmf(c))
    narrow, wide = kde_pmf(c, 1.0)[0], kde_pmf(c, 5.0)[0]
    i = GRID.index(-60)
    assert narrow[i] > wide[i]
    assert wide[i - 8] > narrow[i - 8]
    # symmetric around the reading, centred on it
    assert wide[i - 3] == pytest.approx(wide[i + 3])
    assert np.argmax(wide) == i


def test_gaussian_ml_moments() -> None:
    c = _counts([-70, -66, -62, -66])  # mean -66, ML var 8
    p = gaussian_pmf(c, GRID)[0]
    x = GRID.centres
    assert (p * x).sum() == pytest.approx(-66.0, abs=1e-6)
    assert (p * (x + 66) ** 2).sum() == pytest.approx(8.0 + 1 / 12, rel=0.02)  # + bin quantisation


def test_invalid_config() -> None:
    with pytest.raises(ValueError, match="valid"):
        EstimatorConfig(kind="parzen")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        EstimatorConfig(kernel_width=-1)


def test_relative_m_estimate_is_a_fixed_mixture() -> None:
    few, many = _counts([-60]), _counts([-60] * 50)
    cfg = EstimatorConfig(kind="hist", m_weight=0.0, m_relative=0.25)  # e = 0.2
    for c in (few, many):
        p = estimate_pmf(c, cfg)[0]
        assert p[GRID.index(-60)] == pytest.approx(0.8 + 0.2 / GRID.n_bins)
    # the thesis's constant Phi flattens the few-readings space much more
    thesis = EstimatorConfig(kind="hist")
    assert estimate_pmf(few, thesis)[0].max() < estimate_pmf(many, thesis)[0].max()
    assert np.allclose(estimate_pmf(np.zeros((1, GRID.n_bins)), cfg), 1 / GRID.n_bins)
