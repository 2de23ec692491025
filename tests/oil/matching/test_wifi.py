"""WiFi emission over cells: distances, robust emission, temperature fit, floor scores."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import sparse

from oil.fingerprint.cells import CellFingerprints
from oil.matching.wifi import APNoise, CellWiFiModel, ScanMixture, floor_scores, posterior_positions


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


def _mixture_floor(prior_weight=0.05, heading=None, third=(10.0, 50.0)):
    """Two cells 4 m apart, three survey scans: two on cell 0 (facing east and west), one
    (``third``) on cell 1."""
    from scipy import sparse

    from oil.fingerprint.cells import PlacedScans, RouteCells, fit_cell_fingerprints
    from oil.matching.wifi import ScanMixture

    xy = np.array([[0.0, 0.0], [4.0, 0.0]])
    cells = RouteCells("F1", xy, np.zeros(2, int), np.zeros(2), np.full(2, "s", object),
                       sparse.csr_matrix(np.zeros((2, 2), bool)), 4.0)  # fmt: skip
    x = np.array([[60.0, 20.0], [40.0, 0.0], third])
    placed = PlacedScans(("a", "b"), sparse.csr_matrix(x.astype(np.float32)),
                         np.array([[0, 0], [0, 0], [4.0, 0]]), np.zeros(3, int))  # fmt: skip
    fp = fit_cell_fingerprints(cells, placed, bandwidth=1.5, prior_weight=prior_weight)
    return fp, x, ScanMixture.from_survey(fp, placed, heading)


def test_mixture_equals_the_hand_computed_sum_over_survey_scans():
    fp, x, mix = _mixture_floor()
    # kernel 1.5 m: 4 m away weighs exp(-0.5 (4 / 1.5)^2)
    k = np.exp(-0.5 * (4 / 1.5) ** 2)
    assert mix.weight.toarray() == pytest.approx(np.array([[1, 1, k], [k, k, 1]]))
    m = CellWiFiModel(fp, beta=0.002, eps=0.0, mixture=mix)
    scan = (("a", "zz"), np.array([-45.0, -90.0]))  # a = 55, an unknown AP at 10
    d = m.mixture_distance(m.batch([scan]))
    mean = x.mean(axis=0)  # the floor's mean scan
    by_hand = [((np.array([55.0, 0.0]) - y) ** 2).sum() + 100 for y in [*x, mean]]
    assert d[0] == pytest.approx(by_hand)
    e = np.exp(-0.002 * np.array(by_hand))
    w = mix.weight.toarray()
    p = (w @ e[:3] + 0.05 * e[3]) / (w.sum(axis=1) + 0.05)
    assert m.mixture_loglik(d)[0] == pytest.approx(np.log(p))
    # the robust emission: relative to the best cell, with the outlier floor
    m.eps = 1e-3
    z = np.log(p) - np.log(p).max()
    assert m.mixture_emission(m.batch([scan]))[0] == pytest.approx(
        np.logaddexp(np.log(1e-3), np.log1p(-1e-3) + z)
    )
    assert m.scan_emission(m.batch([scan]))[0] == pytest.approx(
        m.mixture_emission(m.batch([scan]))[0]
    )


def test_mixture_of_one_scan_a_cell_ranks_as_the_distance_emission():
    from scipy import sparse

    from oil.fingerprint.cells import PlacedScans, RouteCells, fit_cell_fingerprints
    from oil.matching.wifi import ScanMixture

    rng = np.random.default_rng(1)
    x = rng.uniform(0, 60, (6, 3))
    xy = np.column_stack([10.0 * np.arange(6), np.zeros(6)])  # one scan on each cell
    cells = RouteCells("F1", xy, np.zeros(6, int), np.zeros(6), np.full(6, "s", object),
                       sparse.csr_matrix(np.zeros((6, 6), bool)), 10.0)  # fmt: skip
    placed = PlacedScans(("a", "b", "c"), sparse.csr_matrix(x.astype(np.float32)), xy,
                         np.arange(6))  # fmt: skip
    # a kernel far narrower than the cells' spacing, no floor-mean component
    fp = fit_cell_fingerprints(cells, placed, bandwidth=1e-3, prior_weight=0.0)
    mix = ScanMixture.from_survey(fp, placed)
    assert mix.weight.toarray() == pytest.approx(np.eye(6))
    mixture = CellWiFiModel(fp, beta=0.003, eps=0.0, mixture=mix)
    plain = CellWiFiModel(fp, beta=0.003, eps=0.0)
    scans = [(("a", "b", "c"), rng.uniform(-90, -40, 3)) for _ in range(5)]
    b = plain.batch(scans)
    z_mix, z_plain = mixture.scan_emission(b), plain.scan_emission(b)
    assert z_mix == pytest.approx(z_plain, abs=1e-3)  # the same, up to float32 means
    assert (np.argsort(z_mix, axis=1) == np.argsort(z_plain, axis=1)).all()


def test_heading_weights_zero_is_the_plain_mixture_and_favour_the_same_heading():
    fp, _, mix = _mixture_floor(heading=np.array([0.0, np.pi, 0.0]))
    m = CellWiFiModel(fp, beta=0.002, eps=0.0, mixture=mix)
    b = m.batch([(("a", "b"), np.array([-40.0, -80.0]))] * 2)  # as survey scan 0
    dj = m.mixture_distance(b)
    plain = m.mixture_loglik(dj)
    heading = np.array([0.0, np.nan])  # facing east; unknown
    assert m.mixture_loglik(dj, heading=heading, heading_kappa=0.0) == pytest.approx(plain)
    z = m.mixture_loglik(dj, heading=heading, heading_kappa=2.0)
    assert z[1] == pytest.approx(plain[1])  # an unknown heading weighs every survey scan alike
    # facing east, cell 0's west-facing scan (farther from this one) weighs exp(-4): higher
    assert z[0, 0] > plain[0, 0]
    w = np.exp(2.0 * (np.cos(np.array([0.0, np.pi, 0.0])) - 1))
    e = np.exp(-0.002 * dj[0])
    wt = mix.weight.toarray() * w[None, :]
    p = (wt @ e[:3] + 0.05 * e[3]) / (wt.sum(axis=1) + 0.05)
    assert z[0] == pytest.approx(np.log(p))


def test_fit_mixture_takes_the_heading_weight_where_it_tells_the_scans_apart():
    # cell 1's east-facing survey scan is alike cell 0's west-facing one: a held-out scan
    # facing west on cell 0 is told apart only by its heading
    fp, x, mix = _mixture_floor(heading=np.array([0.0, np.pi, 0.0]), third=(38.0, 3.0))
    rng = np.random.default_rng(2)
    heading = np.tile([0.0, np.pi], 10)
    vec = np.where(heading[:, None] == 0.0, x[0], x[1]) + rng.normal(0, 2, (20, 2))
    scans = [(("a", "b"), v - 100) for v in vec]
    truth = np.zeros((20, 2))
    m = CellWiFiModel(fp, mixture=mix)
    beta, eps, c = m.fit_mixture(m.batch(scans), truth, heading, radius=1.0,
                                 heading_kappas=(0.0, 1.0, 4.0))  # fmt: skip
    assert (m.beta, m.eps, m.heading_kappa) == (beta, eps, c)
    assert c == 4.0
    m0 = CellWiFiModel(fp, mixture=mix)
    assert m0.fit_mixture(m0.batch(scans), truth, None, radius=1.0,
                          heading_kappas=(0.0, 1.0, 4.0))[2] == 0.0  # fmt: skip
    with pytest.raises(ValueError):
        CellWiFiModel(fp).mixture_distance(m.batch(scans))


# --- the fast grid search of fit_beta against the straightforward one -------------------


def _reference_mass_scores(z, mask, epss):
    g = np.exp(z - z.max(axis=1, keepdims=True))
    g_all, g_near = g.sum(axis=1), np.where(mask, g, 0.0).sum(axis=1)
    n_near, n = mask.sum(axis=1), z.shape[1]
    return [
        float(np.mean(np.log(n_near * e + (1 - e) * g_near) - np.log(n * e + (1 - e) * g_all)))
        for e in epss
    ]


def _reference_fit_beta(m, batch, true_xy, radius, betas, epss, kappas, alphas, joint=False):
    """fit_beta as a plain loop over the grid (as it was before the fast search):
    (beta, eps, kappa, alpha); ``joint``: eps searched with kappa, alpha and beta too."""
    from scipy.spatial import cKDTree

    d = m.sq_distance(batch)
    mask = np.zeros(d.shape, bool)
    for i, near in enumerate(cKDTree(m.fingerprints.xy).query_ball_point(true_xy, radius)):
        mask[i, near] = True
    ok = mask.any(axis=1)
    d, mask = d[ok], mask[ok]
    delta = d - d.min(axis=1, keepdims=True)
    best, arg = -np.inf, (m.beta, m.eps, 0.0, 0.0)
    for b in betas:
        for e, score in zip(epss, _reference_mass_scores(-b * delta, mask, epss), strict=True):
            if score > best:
                best, arg = score, (float(b), float(e), 0.0, 0.0)
    plain_eps = arg[1]
    for k in kappas:
        v = m.support_variance(k)
        for a in alphas:
            for b in betas:
                es = epss if joint else [plain_eps]
                scores = _reference_mass_scores(-b * d / v - a * np.log(v), mask, es)
                for e, score in zip(es, scores, strict=True):
                    if score > best:
                        best, arg = score, (float(b), float(e), float(k), float(a))
    return arg


def _random_floor(seed):
    """A random corridor floor: about half its cells unsurveyed (weight 0, the floor's mean
    scan: equal cells, as on the mall floors), scans near random cells, their positions."""
    rng = np.random.default_rng(seed)
    n, a, s = int(rng.integers(4, 60)), int(rng.integers(1, 6)), int(rng.integers(1, 40))
    xy = np.column_stack([rng.uniform(0, 30, n), rng.uniform(0, 4, n)])
    weight = np.where(rng.random(n) < 0.5, 0.0, rng.exponential(1.0, n))
    prior = rng.uniform(0, 60, a)
    mu = np.where(weight[:, None] == 0, prior, rng.uniform(0, 70, (n, a)))
    aps = tuple(f"ap{j}" for j in range(a))
    fp = CellFingerprints("F1", aps, xy, mu.astype(np.float32), weight, 2.0, prior=prior,
                          prior_weight=0.05)  # fmt: skip
    at = rng.integers(0, n, s)
    scans = [
        (aps, np.where(rng.random(a) < 0.8, mu[c] + rng.normal(0, 6, a), -200.0) - 100) for c in at
    ]
    return fp, scans, xy[at] + rng.normal(0, 2, (s, 2))


@pytest.mark.filterwarnings("ignore:divide by zero encountered in log")  # eps 0
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), grid=st.sampled_from(["default", "wide"]),
       joint=st.booleans())  # fmt: skip
def test_fit_beta_chooses_as_the_plain_grid_search(seed, grid, joint):
    fp, scans, truth = _random_floor(seed)
    betas, epss = None, None
    kappas, alphas = (0.02, 0.05, 0.1, 0.25), (0.0, 2.0, 5.0, 10.0, 20.0)
    if grid == "wide":  # beta 0 and 10, eps 0, a negative alpha, kappa 0 among the others
        betas, epss = np.array([0.0, 1e-3, 0.03, 10.0]), np.array([0.0, 1e-5, 0.1])
        kappas, alphas = (0.0, 1.0, 30.0), (-1.0, 0.0, 3.0)
    m = CellWiFiModel(fp)
    got = m.fit_beta(m.batch(scans), truth, betas=betas, epss=epss, kappas=kappas, alphas=alphas,
                     joint_eps=joint)  # fmt: skip
    ref = CellWiFiModel(fp)
    want = _reference_fit_beta(
        ref, ref.batch(scans), truth, 3.0,
        np.geomspace(1e-4, 1e-1, 13) if betas is None else betas,
        np.array([1e-6, 1e-4, 1e-3, 1e-2]) if epss is None else epss, kappas, alphas, joint,
    )  # fmt: skip
    assert (m.beta, m.eps, m.kappa, m.alpha) == want
    assert got == want[:2]
    if not joint:  # the default, bit for bit
        d = CellWiFiModel(fp)
        d.fit_beta(d.batch(scans), truth, betas=betas, epss=epss, kappas=kappas, alphas=alphas)
        assert (d.beta, d.eps, d.kappa, d.alpha) == want


def test_fit_beta_joint_eps_refits_the_floor_the_support_variance_wants():
    # a random floor (seed 8) where the plain emission's eps (1e-2) is kept by the
    # support variance's fit, while that variance scores best at eps 1e-6
    from oil.matching.wifi import _mass_scores

    fp, scans, truth = _random_floor(8)
    kappas, alphas = (0.02, 0.05, 0.1, 0.25), (0.0, 2.0, 5.0, 10.0, 20.0)
    fixed, joint = CellWiFiModel(fp), CellWiFiModel(fp)
    fixed.fit_beta(fixed.batch(scans), truth, kappas=kappas, alphas=alphas)
    joint.fit_beta(joint.batch(scans), truth, kappas=kappas, alphas=alphas, joint_eps=True)
    assert (fixed.eps, joint.eps) == (1e-2, 1e-6) and joint.kappa > 0

    def score(m):
        mask = m._near_mask(truth, 3.0)
        ok = mask.any(axis=1)
        z = m.kernel_loglik(m.sq_distance(m.batch(scans)))[ok]
        return _mass_scores(z, mask[ok], np.array([m.eps]))[0]

    assert score(joint) > score(fixed) + 1e-3


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_grid_mass_scores_equal_the_mass_scores(seed):
    from oil.matching.wifi import _cell_groups, _grid_mass_scores, _mass_scores

    fp, scans, truth = _random_floor(seed)
    m = CellWiFiModel(fp)
    d = m.sq_distance(m.batch(scans))
    mask = m._near_mask(truth, 3.0)
    d, mask = d[mask.any(axis=1)], mask[mask.any(axis=1)]
    rep, group = _cell_groups(d, fp.weight)
    rows, cols = np.nonzero(mask)
    betas, alphas = np.array([0.0, 1e-4, 3e-3, 0.1, 3.0]), np.array([-2.0, 0.0, 5.0, 20.0])
    epss = np.array([1e-6, 1e-2])
    for kappa in (0.0, 0.25, 5.0):
        v = m.support_variance(kappa)
        fast = _grid_mass_scores(d[:, rep], np.bincount(group), (rows, group[cols]), v[rep],
                                 betas, alphas, epss)  # fmt: skip
        want = [
            [_mass_scores(-b * d / v - a * np.log(v), mask, epss) for b in betas] for a in alphas
        ]
        assert fast.shape == (4, 5, 2)
        np.testing.assert_allclose(fast, want, rtol=1e-12, atol=1e-12)


def test_cell_groups_join_equal_cells_only():
    from oil.matching.wifi import _cell_groups

    d = np.array([[1.0, 2.0, 1.0, 1.0, 2.0], [3.0, 4.0, 3.0, 3.0, 4.0]])
    rep, group = _cell_groups(d, np.array([0.0, 0.0, 0.0, 1.0, 0.0]))
    assert group[0] == group[2] != group[3]  # cell 3: the same distances, another weight
    assert group[1] == group[4] != group[0]
    assert len(rep) == 3 and np.array_equal(d[:, rep][:, group], d)


def test_cell_groups_split_cells_whose_keys_collide(monkeypatch):
    from oil.matching import wifi

    class Zeros:  # a projection that gives every cell the same key
        def standard_normal(self, n):
            return np.zeros(n)

    monkeypatch.setattr(wifi.np.random, "default_rng", lambda seed: Zeros())
    d = np.array([[1.0, 2.0, 1.0], [3.0, 4.0, 3.0]])
    rep, group = wifi._cell_groups(d, np.zeros(3))
    assert np.array_equal(d[:, rep][:, group], d) and group[1] not in (group[0], group[2])


def test_first_best_rescores_near_ties_in_grid_order():
    from oil.matching.wifi import _first_best

    calls = []

    def exact(i):
        calls.append(i)
        return [0.0, 5.0, 5.0, 1.0][i]

    # one clear best: no exact score needed
    assert _first_best(np.array([0.0, 5.0, 4.0, 1.0]), exact) == 1 and calls == []
    # a tie within the tolerance: the exact scores decide, the first of equals wins
    assert _first_best(np.array([0.0, 5.0, 5.0 + 1e-12, 1.0]), exact) == 1 and calls == [1, 2]
    # a point the fast scores could not trust (NaN) is scored exactly
    calls.clear()
    assert _first_best(np.array([0.0, np.nan, 4.0, 1.0]), exact) == 1 and calls == [1, 2]
    assert _first_best(np.full(3, -np.inf), lambda i: -np.inf) is None


def test_a_subsampled_fit_keeps_the_left_out_readings():
    """fit_beta's subsample of a large held-out set keeps each scan's left-out readings
    (``dedup``): a fit on many scans must equal the fit on the scans it picks."""
    from oil.matching.wifi import _subsample, _subsample_index

    m = CellWiFiModel(_fp([[60.0, 40.0], [10.0, 0.0], [35.0, 20.0]]))
    rng = np.random.default_rng(3)
    scans = [(("a", "b"), rng.uniform(-90, -40, 2)) for _ in range(9)]
    exclude = [np.array([i % 2 == 0, False]) for i in range(9)]
    batch = m.batch(scans, exclude=exclude)
    xy = np.zeros((9, 2))
    sub, sub_xy = _subsample(batch, xy, 4)
    pick = _subsample_index(9, 4)
    picked = m.batch([scans[i] for i in pick], exclude=[exclude[i] for i in pick])
    assert sub.masked is not None and len(sub_xy) == 4
    assert np.array_equal(m.sq_distance(sub), m.sq_distance(picked))


def test_blend_is_the_weighted_sum_of_the_two_loglikelihoods():
    fp, _, mix = _mixture_floor()
    kw = {"kappa": 0.25, "alpha": 2.0, "mixture": mix, "mixture_beta": 0.004}
    scans = [(("a", "zz"), np.array([-45.0, -90.0])), (("a", "b"), np.array([-42.0, -55.0]))]
    kernel = CellWiFiModel(fp, beta=0.002, eps=1e-3, kappa=0.25, alpha=2.0)
    b = kernel.batch(scans)
    d = kernel.sq_distance(b)
    v = kernel.support_variance()
    z_k = -0.002 * d / v - 2.0 * np.log(v)
    assert kernel.kernel_loglik(d) == pytest.approx(z_k)
    mixture = CellWiFiModel(fp, beta=0.004, mixture=mix)
    z_m = mixture.mixture_loglik(mixture.mixture_distance(b))
    for w, scale in [(0.3, 1.0), (0.5, 2.0), (1.0, 0.5)]:
        m = CellWiFiModel(fp, beta=0.002, eps=1e-3, blend=w, blend_scale=scale, **kw)
        z = scale * ((1 - w) * z_k + w * z_m)
        z -= z.max(axis=1, keepdims=True)
        robust = np.logaddexp(np.log(1e-3), np.log1p(-1e-3) + z)
        assert m.scan_emission(b) == pytest.approx(robust)
        assert m.scan_emission(b, d) == pytest.approx(robust)  # with the distances given
    # w = 0: the kernel-mean emission as it is, the mixture unused
    m0 = CellWiFiModel(fp, beta=0.002, eps=1e-3, **kw)
    assert m0.scan_emission(b) == pytest.approx(kernel.scan_emission(b))
    with pytest.raises(ValueError, match="needs a mixture"):
        CellWiFiModel(fp, blend=0.5)
    with pytest.raises(ValueError, match="blend must be"):
        CellWiFiModel(fp, mixture=mix, mixture_beta=0.004, blend=1.5)


def test_fit_blend_takes_the_mixture_only_where_it_helps():
    # cell 0's two survey scans (60, 20) and (40, 0) average to cell 1's one, (50, 10): the
    # kernel means are alike, the mixture keeps cell 0's two scans apart
    fp, x, mix = _mixture_floor(third=(50.0, 10.0))
    rng = np.random.default_rng(3)
    truth = np.zeros((20, 2))

    def fit(centre):
        vec = centre + rng.normal(0, 1.5, (20, 2))
        m = CellWiFiModel(fp, beta=0.002, eps=1e-4, mixture=mix, mixture_beta=0.01)
        fitted = m.fit_blend(m.batch([(("a", "b"), v - 100) for v in vec]), truth, radius=1.0)
        assert (m.blend, m.blend_scale, m.eps) == fitted
        return fitted

    # held-out scans as cell 0's first survey scan: the mixture tells the cells apart
    w, scale, eps = fit(x[0])
    assert w > 0
    # held-out scans at the common mean, on cell 0: the mixture points to cell 1, the
    # kernel-mean emission does not; the fit falls back to it (w = 0, scale 1, its eps)
    assert fit(np.array([50.0, 10.0])) == (0.0, 1.0, 1e-4)
    # a 0 among the weights: the kernel-mean emission rescaled (a control); where the
    # kernel means differ, a kernel far too flat for these clean scans takes the largest
    fp, x, mix = _mixture_floor()
    vec = x[0] + rng.normal(0, 1.5, (20, 2))
    m = CellWiFiModel(fp, beta=1e-6, eps=1e-4, mixture=mix, mixture_beta=0.01)
    b = m.batch([(("a", "b"), v - 100) for v in vec])
    assert m.fit_blend(b, truth, radius=1.0, weights=(0.0,), scales=(1.0, 4.0))[:2] == (0.0, 4.0)
    with pytest.raises(ValueError, match="mixture_beta"):
        CellWiFiModel(fp, mixture=mix).fit_blend(CellWiFiModel(fp).batch([]), np.zeros((0, 2)))


def _noise_floor(seed: int, n_cells: int = 7, n_aps: int = 5):
    rng = np.random.default_rng(seed)
    aps = tuple(f"ap{j}" for j in range(n_aps))
    mu = rng.uniform(0, 60, (n_cells, n_aps)) * (rng.random((n_cells, n_aps)) < 0.7)
    scans, exclude = [], []
    for _ in range(4):
        k = int(rng.integers(1, n_aps + 1))
        ids = [str(b) for b in rng.choice(list(aps) + ["zz"], k, replace=False)]
        scans.append((ids, rng.uniform(-100, -30, k)))
        exclude.append(rng.random(k) < 0.3)
    return _fp(mu, aps=aps), scans, exclude, rng


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.booleans())
def test_unit_ap_noise_is_the_plain_distance_bit_for_bit(seed, masked):
    fp, scans, exclude, _ = _noise_floor(seed)
    plain = CellWiFiModel(fp, beta=0.003, eps=1e-3, kappa=0.1, alpha=5.0)
    unit = CellWiFiModel(fp, beta=0.003, eps=1e-3, kappa=0.1, alpha=5.0,
                         noise=APNoise(fp.ap_ids, np.ones(len(fp.ap_ids))))  # fmt: skip
    b = plain.batch(scans, exclude=exclude if masked else None)
    assert np.array_equal(unit.emission_distance(b), plain.sq_distance(b))
    assert np.array_equal(unit.log_emission(b), plain.log_emission(b))
    assert np.array_equal(unit.scan_emission(b), plain.scan_emission(b))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.booleans())
def test_weighted_distance_is_the_per_reading_sum(seed, masked):
    fp, scans, exclude, rng = _noise_floor(seed)
    noise = APNoise(fp.ap_ids, rng.uniform(0, 3, len(fp.ap_ids)),
                    tuple(rng.uniform(0.2, 2, 3)), split=30.0)  # fmt: skip
    m = CellWiFiModel(fp, noise=noise)
    b = m.batch(scans, exclude=exclude if masked else None)
    x, mu = b.x.toarray(), np.asarray(fp.mu, float)
    keep = np.ones_like(x) if b.masked is None else 1.0 - b.masked.toarray()
    h = np.where(x <= 0, noise.level[0], np.where(x > 30.0, noise.level[2], noise.level[1]))
    w = noise.weight[None, :] * h * keep  # (S, A); a left-out reading counts nowhere
    want = (w[:, None, :] * (x[:, None, :] - mu[None, :, :]) ** 2).sum(axis=2)
    np.testing.assert_allclose(m.emission_distance(b), want + b.foreign[:, None], rtol=1e-5,
                               atol=1e-2)  # fmt: skip
    # floor scores and WiFi-only positions stay on the plain distance
    assert np.array_equal(m.sq_distance(b), CellWiFiModel(fp).sq_distance(b))


def test_ap_noise_is_checked_and_not_with_a_mixture():
    with pytest.raises(ValueError, match="one finite weight"):
        APNoise(("a", "b"), np.array([1.0, -1.0]))
    with pytest.raises(ValueError, match="three finite factors"):
        APNoise(("a",), np.ones(1), (1.0, 1.0))  # type: ignore[arg-type]
    fp = _fp([[60.0, 0.0], [0.0, 60.0]])
    mix = ScanMixture(sparse.csr_matrix(fp.mu.astype(float)), sparse.csr_matrix(np.eye(2)),
                      np.array([30.0, 30.0]), 0.05)  # fmt: skip
    with pytest.raises(ValueError, match="not with a mixture"):
        CellWiFiModel(fp, mixture=mix, noise=APNoise(fp.ap_ids, np.ones(2)))


def test_a_left_out_ap_does_not_count():
    # cells differ only in b; with b's weight 0 a scan cannot tell them apart
    fp = _fp([[60.0, 0.0], [60.0, 60.0]])
    m = CellWiFiModel(fp, beta=0.01, eps=0.0, noise=APNoise(("b",), np.zeros(1)))
    d = m.emission_distance(m.batch([(("a", "b"), np.array([-40.0, -40.0]))]))
    assert d[0, 0] == d[0, 1] == 0.0


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.lists(st.sampled_from(["a", "b", "c", "zz"]), min_size=1, max_size=5),
            st.integers(0, 5),
        ),
        min_size=1,
        max_size=6,
    ),
    st.floats(0.0, 1.0),
    st.integers(0, 2**31 - 1),
)
def test_reading_shift_moves_each_readings_share_and_keeps_the_scans_total(scans, kappa, seed):
    rng = np.random.default_rng(seed)
    mu = rng.uniform(0, 70, (4, 3)).astype(np.float32)
    fp = CellFingerprints("F1", ("a", "b", "c"), np.zeros((4, 2)), mu, rng.uniform(0, 3, 4), 2.0,
                          prior=np.zeros(3), prior_weight=0.05)  # fmt: skip
    m = CellWiFiModel(fp, beta=0.01, kappa=kappa)
    sc = [(b, rng.uniform(-95, -30, len(b))) for b, _ in scans]
    k = np.array([kb for _, kb in scans])
    own = [
        np.clip(kb + rng.integers(-3, 1, len(b)), 0, 5)
        for (b, _), (_, kb) in zip(sc, scans, strict=True)
    ]
    shift = m.reading_shift(sc, own, k, 6)
    assert np.allclose(shift.sum(axis=0), 0.0, atol=1e-6)  # the walk's total is kept
    at_scan = [np.full(len(b), kb) for (b, _), kb in zip(sc, k, strict=True)]
    assert np.array_equal(m.reading_shift(sc, at_scan, k, 6), np.zeros((6, 4)))
    # each bin's share is the heard part of -beta D / v: (x^2 - 2 x mu) by hand
    v = m.support_variance() if kappa > 0 else np.ones(4)
    want = np.zeros((6, 4))
    for (b, r), o, kb in zip(sc, own, k, strict=True):
        best: dict[str, tuple[float, int]] = {}
        for bs, rr, oo in zip(b, r, o, strict=True):
            if bs != "zz" and (bs not in best or rr + 100 > best[bs][0]):
                best[bs] = (rr + 100, int(oo))
        for bs, (x, oo) in best.items():
            part = -0.01 * (x * x - 2 * x * mu[:, "abc".index(bs)].astype(float)) / v
            want[oo] += part
            want[kb] -= part
    assert np.allclose(shift, want, atol=1e-6)
