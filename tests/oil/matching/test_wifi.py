"""WiFi emission over cells: distances, robust emission, temperature fit, floor scores."""

from __future__ import annotations

import numpy as np
import pytest

from oil.fingerprint.cells import CellFingerprints
from oil.matching.wifi import CellWiFiModel, floor_scores, posterior_positions


def _fp(mu, floor="F1", aps=("a", "b")) -> CellFingerprints:
    mu = np.asarray(mu, np.float32)
    xy = np.column_stack([np.arange(len(mu), dtype=float), np.zeros(len(mu))])
    return CellFingerprints(floor, aps, xy, mu, np.ones(len(mu)), 2.0)


def test_sq_distance_by_hand():
    m = CellWiFiModel(_fp([[60.0, 0.0], [0.0, 60.0], [30.0, 30.0]]))
    # heard a at -40 (60), b not heard, 'z' unknown to the floor at -70 (30)
    d = m.sq_distance(m.batch([(("a", "z"), np.array([-40.0, -70.0]))]))
    assert np.allclose(d, [[0 + 0 + 900, 3600 + 3600 + 900, 900 + 900 + 900]])
    # a BSSID twice in one scan counts once, with its strongest reading
    d2 = m.sq_distance(m.batch([(("a", "a"), np.array([-45.0, -40.0]))]))
    assert np.isclose(d2[0, 0], 0.0)


def test_robust_emission_floor_and_peak():
    m = CellWiFiModel(_fp([[60.0, 0.0], [0.0, 60.0]]), beta=0.01, eps=1e-3)
    le = m.log_emission(m.batch([(("a",), np.array([-40.0]))]))
    assert le[0, 0] == pytest.approx(0.0, abs=1e-12)  # the best cell: log(eps + 1 - eps)
    # the other cell: D = 7200 -> exp(-72) is negligible next to eps
    assert le[0, 1] == pytest.approx(np.log(1e-3), rel=1e-6)
    g = CellWiFiModel(_fp([[60.0, 0.0], [0.0, 60.0]]), beta=0.01, eps=0.0)
    assert g.log_emission(g.batch([(("a",), np.array([-40.0]))]))[0, 1] == pytest.approx(-72.0)


def test_fit_beta_prefers_sharp_when_scans_are_clean():
    # ten cells 1 m apart, AP 'a' falling 6 dB a metre: clean scans identify their cell
    mu = np.column_stack([60.0 - 6 * np.arange(10), 6 * np.arange(10)])
    m = CellWiFiModel(_fp(mu))
    scans = [(("a", "b"), np.array([r[0] - 100, r[1] - 100])) for r in mu[1:-1]]
    truth = np.column_stack([np.arange(1, 9, dtype=float), np.zeros(8)])
    beta, eps = m.fit_beta(m.batch(scans), truth, radius=0.5)
    assert beta == pytest.approx(0.1) and eps == pytest.approx(1e-6)
    assert (m.beta, m.eps) == (beta, eps)


def test_floor_scores_pick_the_floor_that_knows_the_aps():
    f1 = CellWiFiModel(_fp([[60.0, 40.0]], "F1"))
    f2 = CellWiFiModel(_fp([[50.0, 50.0]], "F2", aps=("c", "d")))
    scans = [(("a", "b"), np.array([-42.0, -61.0])), (("a",), np.array([-40.0]))]
    s = floor_scores([f1, f2], scans)
    assert int(np.argmin(s)) == 0
    assert s[0] == pytest.approx(((2**2 + 1**2) + 40**2) / 2)


def test_posterior_positions():
    xy = np.array([[0.0, 0.0], [10.0, 0.0]])
    p = posterior_positions(np.array([[0.0, 0.0], [0.0, -np.inf]]), xy)
    assert np.allclose(p, [[5.0, 0.0], [0.0, 0.0]])


def test_excluded_readings_count_neither_as_heard_nor_as_missing():
    m = CellWiFiModel(_fp([[60.0, 40.0], [10.0, 0.0]]))
    scan = [(("a", "b", "zz"), np.array([-42.0, -61.0, -50.0]))]
    full = m.sq_distance(m.batch(scan))
    # leaving out b: its (x_b - mu_b)^2 goes, and so does the mu_b^2 a missing b would cost
    d = m.sq_distance(m.batch(scan, exclude=[np.array([False, True, False])]))
    assert d[0].tolist() == pytest.approx([2.0**2 + 50.0**2, 48.0**2 + 50.0**2])
    assert np.all(d <= full)
    # an unknown AP left out no longer counts against the floor
    d = m.sq_distance(m.batch(scan, exclude=[np.array([False, False, True])]))
    assert d[0].tolist() == pytest.approx([2.0**2 + 1.0**2, 48.0**2 + 39.0**2])
    assert m.batch(scan, exclude=[np.zeros(3, bool)]).masked is None
    s = floor_scores([m], scan, exclude=[np.array([True, True, True])])
    assert s[0] == pytest.approx(0.0 + 0.0)  # nothing left: every cell alike, best at 0


def test_support_variance_flattens_barely_surveyed_cells():
    fp = CellFingerprints(
        "F1", ("a", "b"), np.array([[0.0, 0.0], [1.0, 0.0]]),
        np.array([[60.0, 0.0], [0.0, 60.0]], np.float32), np.array([3.95, 0.0]), 2.0,
        prior_weight=0.05,
    )  # fmt: skip
    m = CellWiFiModel(fp, beta=0.01, eps=0.0, kappa=2.0, alpha=3.0)
    # v_c = 1 + kappa / (w_c + m): 1 + 2 / 4 and 1 + 2 / 0.05
    assert m.support_variance().tolist() == pytest.approx([1.5, 41.0])
    le = m.log_emission(m.batch([(("a",), np.array([-40.0]))]))  # D = 0 and 7200
    z = [-3.0 * np.log(1.5), -0.01 * 7200 / 41.0 - 3.0 * np.log(41.0)]
    assert le[0].tolist() == pytest.approx([0.0, z[1] - z[0]])
    # kappa 0: the plain emission, whatever alpha
    plain = CellWiFiModel(fp, beta=0.01, eps=0.0, alpha=3.0)
    assert plain.log_emission(plain.batch([(("a",), np.array([-40.0]))]))[0, 1] == -72.0
    with pytest.raises(ValueError):
        CellWiFiModel(fp, kappa=-1.0)


def test_fit_beta_takes_the_support_variance_where_sparse_cells_mislead():
    # ten cells 1 m apart, AP a falling and b rising 6 dB a metre; cells 5-9 barely
    # surveyed, their fingerprints shrunk half-way to the floor's mean scan
    true_mu = np.column_stack([60.0 - 6 * np.arange(10), 6 * np.arange(10)])
    mu = true_mu.copy()
    mu[5:] = 0.5 * true_mu[5:] + 0.5 * true_mu.mean(axis=0)
    w = np.where(np.arange(10) < 5, 4.0, 0.1)
    xy = np.column_stack([np.arange(10, dtype=float), np.zeros(10)])
    fp = CellFingerprints("F1", ("a", "b"), xy, mu.astype(np.float32), w, 2.0, prior_weight=0.05)
    rng = np.random.default_rng(0)
    scans = [
        (("a", "b"), true_mu[c] - 100 + rng.normal(0, 3, 2)) for c in range(10) for _ in range(3)
    ]
    truth = xy[np.repeat(np.arange(10), 3)]
    plain = CellWiFiModel(fp)
    plain.fit_beta(plain.batch(scans), truth, radius=1.1)
    m = CellWiFiModel(fp)
    m.fit_beta(m.batch(scans), truth, radius=1.1, kappas=(0.1, 1.0), alphas=(0.0, 1.0))
    assert (plain.kappa, plain.alpha) == (0.0, 0.0)
    assert plain.beta == pytest.approx(10**-1.75)
    # the sparse cells' wider likelihood lets a sharper beta fit the well-surveyed ones
    assert (m.kappa, m.alpha) == (1.0, 1.0)
    assert m.beta == pytest.approx(10**-1.25) and m.eps == pytest.approx(1e-6)
