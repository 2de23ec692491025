"""oil.matching.emission: the held-out emission fit the mall evaluation and the service share."""

from __future__ import annotations

import numpy as np

from oil.matching.emission import EmissionParams, _example, fit_emission, held_out_half
from oil.matching.wifi import DEFAULT_BETA


def test_fit_on_the_corridor_pins_the_grid_values():
    cells, walks = _example()
    p = fit_emission(cells, walks, bandwidth=1.5, prior_weight=0.05)
    assert p == EmissionParams(0.1, 1e-6, 0.25, 0.0, "held_out", 4)
    plain = fit_emission(cells, walks, bandwidth=1.5, prior_weight=0.05, kappas=())
    assert (plain.beta, plain.eps, plain.kappa, plain.alpha) == (0.1, 1e-6, 0.0, 0.0)


def test_held_out_half_is_the_odd_walks_at_their_waypoints():
    cells, walks = _example()
    half = held_out_half(cells, walks, bandwidth=1.5, prior_weight=0.05)
    assert not isinstance(half, str)
    np.testing.assert_allclose(half.xy[:10, 0], np.arange(0.5, 10.0))  # 1 m/s from x = 0
    assert half.model.fingerprints.weight.sum() > 0 and half.walks == 4


def test_too_few_walks_or_no_held_out_scans_leave_the_defaults():
    cells, walks = _example()
    one = fit_emission(cells, walks[:1], bandwidth=1.5, prior_weight=0.05)
    assert one == EmissionParams(fitted="too_few_walks", walks=1) and one.beta == DEFAULT_BETA
    late = (walks[1][0], np.array([20.0, 30.0]), walks[1][2])  # its scans before its path
    none = fit_emission(cells, [walks[0], late], bandwidth=1.5, prior_weight=0.05)
    assert (none.fitted, none.eps, none.kappa) == ("no_held_out_scans", 1e-4, 0.0)


def test_wire_round_trip_and_older_documents():
    p = EmissionParams(0.02, 1e-3, 0.1, 5.0, "held_out", 7)
    assert EmissionParams.from_wire(p.to_wire()) == p
    assert EmissionParams.from_wire(None) == EmissionParams.from_wire({}) == EmissionParams()
    m = p.model(_example_fingerprints())
    assert (m.beta, m.eps, m.kappa, m.alpha) == (0.02, 1e-3, 0.1, 5.0)


def _example_fingerprints():
    from oil.fingerprint.cells import fit_cell_fingerprints, place_scans

    cells, walks = _example()
    return fit_cell_fingerprints(cells, place_scans(walks, min_readings=1), bandwidth=1.5)


def _noisy_ap_walks(n_walks: int, seed: int):
    """Walks along the example corridor with APs ``a`` (fades), ``b`` (grows), 2 dB a metre
    with 2 dB of noise, and ``n``: heard everywhere at a random level (pure noise)."""
    rng = np.random.default_rng(seed)
    cells, _ = _example()
    way_t, way_xy = np.array([0.0, 10.0]), np.array([[0.0, 0.0], [10.0, 0.0]])
    walks = []
    for _ in range(n_walks):
        x = np.arange(0.5, 10.0, 0.5)
        sc = [(("a", "b", "n"), np.array([-40 - 2 * v, -70 + 2 * v, rng.uniform(-90, -30)])
               + np.r_[rng.normal(0, 2, 2), 0.0], float(v)) for v in x]  # fmt: skip
        walks.append((sc, way_t, way_xy))
    return cells, walks


def test_a_pure_noise_ap_is_weighted_down_and_the_weighted_model_localizes_better():
    from oil.fingerprint.cells import fit_cell_fingerprints, place_scans
    from oil.matching.emission import fit_ap_noise, fit_noise_emission, swapped_half
    from oil.matching.wifi import posterior_positions

    cells, walks = _noisy_ap_walks(8, seed=1)
    kw = {"bandwidth": 1.5, "prior_weight": 0.05}
    noise = fit_ap_noise(swapped_half(cells, walks, **kw))
    w = dict(zip(noise.ap_ids, noise.weight, strict=True))
    # n: uniform over 60 dB (300 dB^2); a, b: 2 dB and the 1.5 m kernel's bias
    assert w["n"] < 0.6 < 1.0 < min(w["a"], w["b"]) and min(w["a"], w["b"]) > 4 * w["n"]
    half = held_out_half(cells, walks, **kw)
    weighted = fit_noise_emission(half, noise)
    plain = fit_emission(cells, walks, **kw)
    assert weighted.ap_noise is not None and plain.ap_noise is None
    fp = fit_cell_fingerprints(cells, place_scans(walks, min_readings=1), **kw)
    _, test = _noisy_ap_walks(4, seed=2)
    scans = [(s[0], s[1]) for walk in test for s in walk[0]]
    truth = np.array([s[2] for walk in test for s in walk[0]])

    def error(p: EmissionParams) -> float:
        m = p.model(fp)
        xy = posterior_positions(m.log_emission(m.batch(scans)), fp.xy)
        return float(np.mean(np.abs(xy[:, 0] - truth)))

    assert error(weighted) < 0.9 * error(plain)  # measured 0.79 against 0.97 m


def test_the_swapped_half_holds_out_the_even_walks():
    from oil.matching.emission import swapped_half

    cells, walks = _example()
    half = swapped_half(cells, walks, bandwidth=1.5, prior_weight=0.05)
    # the held-out scans are walks 0 and 2 (AP a at -30 - 5 x + k, k = 0 then 2)
    a = half.model.index_["a"]
    x = half.batch.x.toarray()[:, a]
    np.testing.assert_allclose(x[:10], 70 - 5 * np.arange(0.5, 10.0))
    np.testing.assert_allclose(x[10:], 72 - 5 * np.arange(0.5, 10.0))


def test_ap_noise_on_the_wire():
    from oil.matching.wifi import APNoise

    noise = APNoise(("b", "a"), np.array([0.0, 2.0]), (1.0, 0.5, 1.0), 30.0)
    p = EmissionParams(0.02, 1e-3, 0.1, 5.0, "held_out", 7, noise)
    back = EmissionParams.from_wire(p.to_wire())
    assert back.ap_noise is not None and back.ap_noise.split == 30.0
    assert back.ap_noise.level == (1.0, 0.5, 1.0) and back.ap_noise.ap_ids == ("b", "a")
    m = back.model(_example_fingerprints())  # its APs ("a", "b")
    assert m.ap_weight_ is not None and m.ap_weight_.tolist() == [2.0, 0.0]
    assert "ap_noise" not in EmissionParams(0.02).to_wire()  # older documents unchanged


def test_fixed_support_keeps_the_plain_fits_kappa_and_alpha(monkeypatch):
    from oil.matching.emission import fit_ap_noise, fit_noise_emission, swapped_half
    from oil.matching.wifi import CellWiFiModel

    grids, fit_beta = [], CellWiFiModel.fit_beta

    def spy(self, *a, **k):  # type: ignore[no-untyped-def]
        grids.append((tuple(k["kappas"]), tuple(k["alphas"]), self.noise is not None))
        return fit_beta(self, *a, **k)

    monkeypatch.setattr(CellWiFiModel, "fit_beta", spy)
    cells, walks = _noisy_ap_walks(8, seed=1)
    kw = {"bandwidth": 1.5, "prior_weight": 0.05}
    noise = fit_ap_noise(swapped_half(cells, walks, **kw))
    fixed = fit_noise_emission(held_out_half(cells, walks, **kw), noise, fixed_support=True)
    plain_grid = grids[0]  # the plain fit (kappa 0.25, alpha 20 on this corridor)
    assert not plain_grid[2] and len(plain_grid[0]) > 1
    assert grids[1:] == [((0.25,), (20.0,), True)] * 2  # both powers: the plain fit's
    assert fixed.ap_noise is not None and (fixed.kappa, fixed.alpha) in {(0.25, 20.0), (0.0, 0.0)}
