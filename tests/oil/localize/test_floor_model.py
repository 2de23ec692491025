"""The discriminative floor classifier and its place in the hybrid localizer's floor vote."""

from __future__ import annotations

import numpy as np
import pytest

from oil.fingerprint import FingerprintDB
from oil.localize import HybridLocalizer, ReferenceScans
from oil.localize.floor_model import DEFAULT_FLOOR_MODEL_WEIGHT, FloorClassifier


def _building(rng: np.random.Generator, n: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Three floors, six APs: APs 2f and 2f+1 are loud on floor f, faint one floor away."""
    floors = np.repeat(np.arange(3), n)
    x = np.full((floors.size, 6), np.nan)
    for i, f in enumerate(floors):
        for a in range(6):
            d = abs(a // 2 - f)
            if d <= 1:
                x[i, a] = -45.0 - 30.0 * d + rng.normal(0, 4)
    return x, floors


def test_it_separates_floors_and_is_a_distribution_per_building() -> None:
    rng = np.random.default_rng(0)
    x, floors = _building(rng)
    # a second building (code 1) with two floors of its own APs appended as columns
    x2 = np.full((40, 8), np.nan)
    x2[:20, 6], x2[20:, 7] = -50.0, -50.0
    xa = np.vstack([np.c_[x, np.full((x.shape[0], 2), np.nan)], x2])
    fa = np.r_[floors, np.repeat([3, 4], 20)]
    ba = np.r_[np.zeros(floors.size, int), np.ones(40, int)]
    fc = FloorClassifier().fit(xa, fa, ba, n_floors=6)  # floor 5: no scans
    assert list(fc.floor_building_) == [0, 0, 0, 1, 1, -1]
    xt, ft = _building(np.random.default_rng(1), n=20)
    hits = 0
    for row, f in zip(xt, ft, strict=True):
        h = np.flatnonzero(~np.isnan(row))
        p = fc.proba_indexed(h, row[h])
        assert p[:3].sum() == pytest.approx(1.0) and p[3:5].sum() == pytest.approx(1.0)
        assert p[5] == 0.0
        hits += int(np.argmax(p[:3]) == f)
    assert hits >= 0.9 * ft.size
    # a gain change of the whole scan barely moves it (unit-norm features)
    h = np.array([0, 1, 2])
    p1 = fc.proba_indexed(h, np.array([-50.0, -52.0, -80.0]))
    p2 = fc.proba_indexed(h, np.array([-55.0, -57.0, -85.0]))
    assert int(np.argmax(p1[:3])) == int(np.argmax(p2[:3])) == 0


def test_stronger_l2_gives_flatter_probabilities() -> None:
    x, floors = _building(np.random.default_rng(2))
    b = np.zeros(floors.size, int)
    row = x[0]
    h = np.flatnonzero(~np.isnan(row))
    sharp = FloorClassifier(l2=1e-5).fit(x, floors, b).proba_indexed(h, row[h])
    flat = FloorClassifier(l2=1.0).fit(x, floors, b).proba_indexed(h, row[h])
    assert sharp.max() > flat.max() > 1 / 3


def _hybrid_inputs() -> tuple[FingerprintDB, ReferenceScans]:
    x, floors = _building(np.random.default_rng(3), n=30)
    aps = [f"ap{j}" for j in range(6)]
    db = FingerprintDB()
    for f in range(3):
        rows = x[floors == f]
        db.add_matrix(f"s{f}", rows, aps)
        db.set_space_info(f"s{f}", position=(0.0, 0.0), building="B", floor=str(f))
    refs = ReferenceScans(x, aps, np.zeros((x.shape[0], 2)), [f"s{f}" for f in floors])
    return db, refs


def test_the_hybrid_option_is_on_by_default_and_off_at_weight_zero() -> None:
    db, refs = _hybrid_inputs()
    on = HybridLocalizer().fit(db, refs)
    off = HybridLocalizer(floor_model_weight=0.0).fit(db, refs)
    assert on.floor_model_weight == DEFAULT_FLOOR_MODEL_WEIGHT == 0.2
    assert off.floor_model_ is None and on.floor_model_ is not None
    scan = {"ap2": -50.0, "ap3": -52.0, "ap0": -78.0, "ap4": -80.0}
    a, b = off.localize(scan), on.localize(scan)
    assert a.floor == b.floor == "1"
    # fingerprints alone: no classifier (nothing to fit it on), the hierarchical localizer
    assert HybridLocalizer(floor_model_weight=0.3).fit(db).floor_model_ is None
    with pytest.raises(ValueError, match="floor_model_weight"):
        HybridLocalizer(floor_model_weight=1.5).fit(db, refs)


def _two_wings() -> tuple[FingerprintDB, ReferenceScans]:
    """The three floors of :func:`_building`, each in two spaces (x < 15 m, x >= 15 m),
    with reference scans at random positions."""
    rng = np.random.default_rng(3)
    x, floors = _building(rng, n=30)
    aps = [f"ap{j}" for j in range(6)]
    pos = np.c_[rng.uniform(0, 30, floors.size), rng.uniform(0, 10, floors.size)]
    wing = (pos[:, 0] >= 15).astype(int)
    db = FingerprintDB()
    for f in range(3):
        for w in range(2):
            db.add_matrix(f"s{f}{w}", x[(floors == f) & (wing == w)], aps)
            db.set_space_info(f"s{f}{w}", position=(7.5 + 15 * w, 5.0), building="B", floor=str(f))
    return db, ReferenceScans(x, aps, pos, [f"s{f}{w}" for f, w in zip(floors, wing, strict=True)])


def test_an_unknown_scan_keeps_the_position_without_the_classifier() -> None:
    db, refs = _two_wings()
    loc = HybridLocalizer().fit(db, refs)
    every = HybridLocalizer(floor_model_weak_position=False).fit(db, refs)
    # a weak scan whose floor the classifier changes (1; 0 without it)
    cols, rssi = loc.encode({"ap0": -56.35, "ap2": -64.29, "ap3": -59.92})
    r, r_all = loc.localize_indexed(cols, rssi), every.localize_indexed(cols, rssi)
    r_without = loc.localize_indexed(cols, rssi, floor_model=False)
    assert r.unknown and (r.floor, r_all.floor, r_without.floor) == ("1", "1", "0")
    assert r.position == r_without.position != r_all.position
    assert r.best is not None and r.best.startswith("s1")  # the spaces: the classifier's floor
    rng = np.random.default_rng(7)
    moved = 0
    for _ in range(200):
        scan = {a: float(rng.uniform(-100, -40)) for a in refs.ap_ids if rng.random() < 0.6}
        if not scan:
            continue
        cols, rssi = loc.encode(scan)
        r, r_all = loc.localize_indexed(cols, rssi), every.localize_indexed(cols, rssi)
        assert r.floor == r_all.floor  # the floor is always the classifier's
        if r.unknown:
            assert r.position == loc.localize_indexed(cols, rssi, floor_model=False).position
            moved += r.position != r_all.position
        else:
            assert r.position == r_all.position
    assert moved >= 5


def test_at_weight_one_the_floor_mass_is_the_classifier() -> None:
    db, refs = _hybrid_inputs()
    loc = HybridLocalizer(
        floor_model_weight=1.0, floor_weight=1.0, vote_min_mass=0.0, vote_floors=3
    ).fit(db, refs)
    assert loc.floor_model_ is not None
    for f in range(3):
        scan = {f"ap{2 * f}": -48.0, f"ap{2 * f + 1}": -50.0}
        cols, rssi = loc.encode(scan)
        p = loc.floor_model_.proba_indexed(cols, rssi)
        assert loc.localize(scan).floor == str(int(np.argmax(p))) == str(f)


def _dense_proba(fc: FloorClassifier, cols: np.ndarray, rssi: np.ndarray) -> np.ndarray:
    """The classifier's probabilities the long way: the features of one dense row, the
    logits of every floor, the softmax within each building (a floor without scans: 0)."""
    row = np.full(fc.n_aps_, np.nan)
    row[cols] = rssi
    heard = ~np.isnan(row)
    s = np.where(heard, np.clip((row + fc.shift) / fc.shift, 0.0, None), 0.0) ** fc.power
    v = np.r_[heard / np.sqrt(max(heard.sum(), 1)), s / max(np.linalg.norm(s), 1e-12)]
    z = v @ fc.weights_ + fc.bias_
    p = np.zeros(z.size)
    for b in set(fc.floor_building_.tolist()) - {-1}:
        on = fc.floor_building_ == b
        e = np.exp(z[on] - z[on].max())
        p[on] = e / e.sum()
    return p


def test_one_building_softmax_in_floats_matches_the_dense_softmax() -> None:
    rng = np.random.default_rng(4)
    x, floors = _building(rng)
    one = FloorClassifier().fit(x, floors, np.zeros(floors.size, int))
    assert one.one_building_  # three floors in code order, one building: plain floats
    two = FloorClassifier().fit(x, floors, (floors > 0).astype(int))  # {0}, {1, 2}
    assert not two.one_building_
    gap = FloorClassifier().fit(x, floors, np.zeros(floors.size, int), n_floors=4)
    assert not gap.one_building_  # floor 3 has no scans
    for row in _building(np.random.default_rng(5), n=5)[0]:
        h = np.flatnonzero(~np.isnan(row))
        for fc in (one, two, gap):
            want = _dense_proba(fc, h, row[h])
            np.testing.assert_allclose(fc.proba_indexed(h, row[h]), want, rtol=1e-12, atol=1e-15)
        assert one.proba_list(h, row[h]) == one.proba_indexed(h, row[h]).tolist()


def test_the_pooled_floor_mass_is_the_normalised_log_linear_pool() -> None:
    # nb_mass ** (1 - w) * (p_lr * building mass) ** w over the floors with mass, normalised
    rng = np.random.default_rng(6)
    x, floors = _building(rng)
    db = FingerprintDB()
    for f in range(3):
        for s in range(2):
            rows = x[floors == f][s::2]
            db.add_matrix(f"f{f}s{s}", rows, [f"a{a}" for a in range(6)])
            db.set_space_info(f"f{f}s{s}", position=(float(s), 0.0), building="0", floor=str(f))
    sids = [f"f{f}s{i % 2}" for f, i in zip(floors, range(floors.size), strict=True)]
    refs = ReferenceScans(x, [f"a{a}" for a in range(6)], np.zeros((x.shape[0], 2)), sids)
    loc = HybridLocalizer(floor_model_weight=0.3).fit(db, refs)
    assert loc.floor_model_ is not None and loc.floor_model_.one_building_
    cols = np.array([loc.ap_index_[a] for a in ("a0", "a2", "a3")])
    rssi = np.array([-50.0, -70.0, -80.0])
    code = {str(f): c for f, c in zip(loc.arrays_.floors, loc.floor_code_, strict=True)}
    for nb_mass in (np.array([0.5, 0.3, 0.2]), np.array([0.0, 0.9, 0.1])):
        m = np.zeros(loc.n_floors_)
        m[[code["0"], code["1"], code["2"]]] = nb_mass
        lr = np.maximum(loc.floor_model_.proba_indexed(cols, rssi) * m.sum(), 1e-12)
        want = np.where(m > 0, m**0.7 * lr**0.3, 0.0)
        got = loc._pooled_floor_mass(cols, rssi, m)
        np.testing.assert_allclose(got, want / want.sum(), rtol=1e-12)
        assert got[m == 0].tolist() == [0.0] * int((m == 0).sum())
