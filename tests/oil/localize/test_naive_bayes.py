"""The localizer against hand-computed examples (2-3 spaces, 2 APs)."""

import dataclasses

import numpy as np
import pytest

from oil.fingerprint.database import FingerprintDB
from oil.fingerprint.estimators import EstimatorConfig, RSSIGrid
from oil.localize.naive_bayes import NaiveBayesLocalizer

GRID = RSSIGrid(-10, -1)  # 10 bins: small enough to compute by hand
HIST = EstimatorConfig(kind="hist", m_weight=10.0, grid=GRID)


def _db() -> FingerprintDB:
    db = FingerprintDB(GRID)
    # A: AP "x" twice at -5, AP "y" once at -8 (2 scans). B: "x" at -2 (1 scan). C: "y" at -3.
    db.add_scans("A", [{"x": -5, "y": -8}, {"x": -5}])
    db.add_scans("B", [{"x": -2}])
    db.add_scans("C", [{"y": -3}])
    for s, pos in {"A": (0.0, 0.0), "B": (10.0, 0.0), "C": (0.0, 10.0)}.items():
        db.set_space_info(s, position=pos, building="0", floor=s)
    return db


def _p(n_hits: int, n: int, phi: float = 10.0, nb: int = 10) -> float:
    """Eq. 2.5 for one bin of a histogram: (N * hits/N + Phi / nb) / (N + Phi)."""
    return (n_hits + phi / nb) / (n + phi)


def test_strength_matches_hand_computation() -> None:
    loc = NaiveBayesLocalizer("strength", estimator=HIST, min_evidence=-np.inf, top_k=2).fit(_db())
    res = loc.localize({"x": -5, "y": -8})
    # Eq. 2.4: product over heard APs of p(s_i | l)
    lik = {
        "A": _p(2, 2) * _p(1, 1),
        "B": _p(0, 1) * 0.1,  # B never heard y -> uniform (N = 0)
        "C": 0.1 * _p(0, 1),
    }
    z = sum(lik.values())
    for s, v in lik.items():
        assert res.probability(s) == pytest.approx(v / z)
    assert res.best == "A" and not res.unknown
    assert res.posterior.sum() == pytest.approx(1.0)
    assert [s for s, _ in res.top_k] == ["A", "B"] or [s for s, _ in res.top_k] == ["A", "C"]
    # position = posterior-weighted centroid of the top-2
    (s1, p1), (s2, p2) = res.top_k
    pos = {"A": (0.0, 0.0), "B": (10.0, 0.0), "C": (0.0, 10.0)}
    expect = (np.array(pos[s1]) * p1 + np.array(pos[s2]) * p2) / (p1 + p2)
    assert res.position == pytest.approx(tuple(expect))
    assert res.floor == "A"


def test_detection_and_hybrid_match_hand_computation() -> None:
    db = _db()
    w, pr = 1.0, 0.5

    def det(d, n):
        return (d + w * pr) / (n + w)

    p = {  # p(J=1|l) for (space, ap)
        ("A", "x"): det(2, 2),
        ("A", "y"): det(1, 2),
        ("B", "x"): det(1, 1),
        ("B", "y"): det(0, 1),
        ("C", "x"): det(0, 1),
        ("C", "y"): det(1, 1),
    }
    scan = {"x": -2}  # y absent
    # Eq. 4.2
    loc = NaiveBayesLocalizer("detection", min_evidence=-np.inf).fit(db)
    res = loc.localize(scan)
    lik = {s: p[(s, "x")] * (1 - p[(s, "y")]) for s in "AB"}  # C shares no heard AP
    z = sum(lik.values())
    assert res.space_ids == ("B", "A") or res.space_ids == ("A", "B")
    for s in "AB":
        assert res.probability(s) == pytest.approx(lik[s] / z)
    # Eq. 4.3 with alpha = 0.5
    loc = NaiveBayesLocalizer("hybrid", alpha=0.5, estimator=HIST, min_evidence=-np.inf).fit(db)
    res = loc.localize(scan)
    strength = {"A": _p(0, 2), "B": _p(1, 1)}
    lik = {s: p[(s, "x")] * strength[s] * (1 - p[(s, "y")]) ** 0.5 for s in "AB"}
    z = sum(lik.values())
    for s in "AB":
        assert res.probability(s) == pytest.approx(lik[s] / z)
    assert res.best == "B"


def test_alpha_zero_hybrid_ignores_absence() -> None:
    db = _db()
    a0 = NaiveBayesLocalizer("hybrid", alpha=0.0, min_evidence=-np.inf).fit(db)
    res = a0.localize({"x": -5})
    # with alpha = 0 only heard APs count: p(J=1|l) p(s|1,l)
    ll, _, shared = a0.log_likelihoods(*a0.encode({"x": -5}))
    assert np.isfinite(ll[shared > 0]).all() and res.best == "A"


def test_prior_and_floor_prior() -> None:
    loc = NaiveBayesLocalizer("strength", estimator=HIST, min_evidence=-np.inf).fit(_db())
    scan = {"x": -5, "y": -8}
    assert loc.localize(scan).best == "A"
    res = loc.localize(scan, prior=loc.floor_prior(floor="B"))
    assert res.best == "B" and res.space_ids == ("B",)
    res = loc.localize(scan, prior={"C": 1.0})
    assert res.best == "C"


def test_unknown_location() -> None:
    loc = NaiveBayesLocalizer(estimator=HIST, min_evidence=0.5).fit(_db())
    res = loc.localize({"zz": -50})
    assert res.unknown and res.reason == "no_fingerprinted_ap" and res.best is None
    assert loc.localize({}).unknown
    assert loc.localize({"x": float("nan")}).reason == "no_fingerprinted_ap"
    # heard, but at a strength no space has seen: weak evidence (posterior still given)
    weak = loc.localize({"x": -10})
    assert weak.unknown and weak.reason == "weak_evidence" and weak.best is not None
    strong = loc.localize({"x": -5, "y": -8})
    assert not strong.unknown and strong.evidence > 0.5


def test_unfitted_and_bad_params() -> None:
    with pytest.raises(RuntimeError):
        NaiveBayesLocalizer().localize({"x": -50})
    with pytest.raises(ValueError, match="valid"):
        NaiveBayesLocalizer("wifi").fit(_db())  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        NaiveBayesLocalizer("hybrid", alpha=2.0).fit(_db())


def test_vectorised_equals_bruteforce_on_random_db() -> None:
    rng = np.random.default_rng(0)
    db = FingerprintDB()
    aps = [f"ap{i}" for i in range(12)]
    for s in range(15):
        for _ in range(3):
            heard = rng.choice(aps, size=5, replace=False)
            db.add_scans(f"s{s}", [{a: float(rng.integers(-95, -40)) for a in heard}])
    est = EstimatorConfig(kind="kde", kernel_width=3.0)
    loc = NaiveBayesLocalizer("hybrid", alpha=0.4, estimator=est, min_evidence=-np.inf).fit(db)
    scan = {a: float(rng.integers(-95, -40)) for a in rng.choice(aps, size=6, replace=False)}
    ll, _, _ = loc.log_likelihoods(*loc.encode(scan))
    # brute force Eq. 4.3 over every space and every AP
    from oil.fingerprint.estimators import estimate_pmf

    arr = loc.arrays_
    for si, sid in enumerate(arr.space_ids):
        fp = db.space(sid)
        tot = 0.0
        for a in arr.ap_ids:
            row = fp.counts.get(a, np.zeros(db.grid.n_bins))
            pdet = (row.sum() + 0.5) / (fp.n_scans + 1.0)
            if a in scan:
                pmf = estimate_pmf(row[None], est)[0]
                tot += np.log(pdet) + np.log(pmf[db.grid.index(scan[a])])
            else:
                tot += 0.4 * np.log(1 - pdet)
        ll_ref = tot
        if si == 0:
            offset = ll[0] - ll_ref
        assert ll[si] - ll_ref == pytest.approx(offset, abs=1e-3)


def test_spread_and_uncertainty_radius() -> None:
    from oil.localize.uncertainty import DEFAULT_RADIUS_MODELS

    loc = NaiveBayesLocalizer("strength", estimator=HIST, min_evidence=-np.inf, top_k=3)
    res = loc.fit(_db()).localize({"x": -5, "y": -8})
    pos = np.array([(0.0, 0.0), (10.0, 0.0), (0.0, 10.0)])
    w = np.array([res.probability(s) for s in ("A", "B", "C")])
    xy = np.asarray(res.position)
    assert xy == pytest.approx(w @ pos / w.sum())
    # the posterior-weighted RMS distance of the top-k centroids from the position
    rms = np.sqrt((w * ((pos - xy) ** 2).sum(1)).sum() / w.sum())
    assert res.spread == pytest.approx(rms) and res.spread > 0
    model = DEFAULT_RADIUS_MODELS["fingerprints"]
    for level in (0.68, 0.95):
        assert res.radius(level) == pytest.approx(model.radius(res, level))
    assert res.radius(0.95) > res.radius(0.68)
    # one candidate: no spread; a smaller radius than with the spread
    one = loc.localize({"x": -5, "y": -8}, prior={"C": 1.0})
    assert one.spread == pytest.approx(0.0)
    assert one.floor_probability is None
    assert one.radius() < model.radius(dataclasses.replace(one, spread=res.spread), 0.68)


@pytest.mark.parametrize("params", [{"top_k": 0}, {"temperature": 0.0}])
def test_bad_top_k_or_temperature_is_named(params) -> None:
    with pytest.raises(ValueError, match=r"^top_k must be >= 1 and temperature > 0$"):
        NaiveBayesLocalizer(**params).fit(_db())


def test_top_k_one_and_an_unknown_scan() -> None:
    loc = NaiveBayesLocalizer(top_k=1, min_evidence=-np.inf).fit(_db())
    assert len(loc.localize({"x": -5.0}).top_k) == 1
    res = loc.localize({"nobody-knows": -50.0})
    assert res.unknown and res.best is None
    assert res.posterior.shape == (0,) and res.evidence == float("-inf")


def test_position_from_the_located_candidates_only() -> None:
    # Two spaces, the second without a position: the position is the first one's.
    db = FingerprintDB()
    rng = np.random.default_rng(0)
    db.add_matrix("p", np.array([[-50.0, -60.0]]) + rng.normal(0, 1, (10, 2)), ["a", "b"])
    db.add_matrix("q", np.array([[-55.0, -58.0]]) + rng.normal(0, 1, (10, 2)), ["a", "b"])
    db.set_space_info("p", position=(3.0, 4.0))
    loc = NaiveBayesLocalizer(top_k=2, min_evidence=-np.inf).fit(db)
    res = loc.localize({"a": -52.0, "b": -59.0})
    assert len(res.top_k) == 2
    assert res.position == (3.0, 4.0)


@pytest.mark.parametrize("half", [(np.nan, 7.0), (7.0, np.nan)])
def test_a_half_located_candidate_is_not_located(half) -> None:
    # A candidate whose position has one NaN coordinate is as unlocated as one with two: the
    # position (and its spread) come from the fully located candidates only, never NaN.
    db = FingerprintDB()
    rng = np.random.default_rng(0)
    db.add_matrix("p", np.array([[-50.0, -60.0]]) + rng.normal(0, 1, (10, 2)), ["a", "b"])
    db.add_matrix("q", np.array([[-55.0, -58.0]]) + rng.normal(0, 1, (10, 2)), ["a", "b"])
    db.set_space_info("p", position=(3.0, 4.0))
    db.set_space_info("q", position=half)
    loc = NaiveBayesLocalizer(top_k=2, min_evidence=-np.inf).fit(db)
    res = loc.localize({"a": -52.0, "b": -59.0})
    assert len(res.top_k) == 2
    assert res.position == (3.0, 4.0) and res.spread == 0.0


def test_bins_round_and_clip_to_the_grid() -> None:
    loc = NaiveBayesLocalizer(estimator=HIST).fit(_db())  # GRID: bins at -10..-1 dBm
    x = np.array([-30.0, -10.4, -9.6, -9.2, -1.0, 0.0, 12.0])
    assert loc._bins(x).tolist() == [0, 0, 0, 1, 9, 9, 9]
    assert loc._bins(x).tolist() == GRID.index(x).tolist()


def test_encode_nothing_known_and_offsets_and_building_prior() -> None:
    loc = NaiveBayesLocalizer(estimator=HIST).fit(_db())
    cols, rssi = loc.encode({"nobody-knows": -5.0})
    assert (cols.shape, rssi.shape) == ((0,), (0,))
    with pytest.raises(ValueError, match="^rssi_offsets must hold at least one offset"):
        NaiveBayesLocalizer(estimator=HIST, rssi_offsets=()).fit(_db())
    db = _db()
    db.set_space_info("C", building="1")
    two = NaiveBayesLocalizer(estimator=HIST).fit(db)
    prior = dict(zip(two.arrays_.space_ids, two.floor_prior(building="1").tolist(), strict=True))
    assert prior == {"A": 0.0, "B": 0.0, "C": pytest.approx(1.0)}
