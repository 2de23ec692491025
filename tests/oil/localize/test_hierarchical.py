"""HierarchicalLocalizer: building, then floor, then space by naive Bayes."""

import numpy as np
import pytest

from oil.fingerprint.database import FingerprintDB
from oil.fingerprint.estimators import RSSIGrid
from oil.localize import HierarchicalLocalizer


def test_tuned_estimator_follows_the_fingerprints_grid() -> None:
    # A database on a narrower grid than the default: the tuned estimator is built on the
    # fingerprints' own grid (a naive Bayes on another grid refuses the tables).
    grid = RSSIGrid(-100, -30)
    db = FingerprintDB(grid=grid)
    rng = np.random.default_rng(0)
    for s, x in enumerate((0.0, 10.0)):
        r = np.array([[-40.0 - 20 * s, -60.0 + 20 * s]]) + rng.normal(0, 1, (10, 2))
        db.add_matrix(f"s{s}", r, ["a", "b"])
        db.set_space_info(f"s{s}", position=(x, 0.0), building="0", floor="0")
    loc = HierarchicalLocalizer().fit(db)
    assert loc.nb_.grid_ == grid
    assert loc.localize({"a": -40.0, "b": -60.0}).best == "s0"
    assert loc.localize({"a": -60.0, "b": -40.0}).best == "s1"


def _two_floors() -> FingerprintDB:
    db = FingerprintDB()
    rng = np.random.default_rng(1)
    for f in (0, 1):
        for s in range(2):
            mean = np.array([-40.0 - 15 * s, -55.0 + 15 * s, -50.0 - 10 * f])
            db.add_matrix(f"f{f}s{s}", mean + rng.normal(0, 3, (10, 3)), ["a", "b", "c"])
            db.set_space_info(f"f{f}s{s}", position=(10.0 * s, 0.0), building="0", floor=str(f))
    return db


def test_floor_and_building_probabilities_are_naive_bayes_masses() -> None:
    # One building: P(building) = 1 and P(floor) = the flat naive Bayes's posterior mass on
    # that floor's spaces (the hierarchy's first stage uses the same model).
    loc = HierarchicalLocalizer(temperature=4.0).fit(_two_floors())
    scan = {"a": -45.0, "b": -50.0, "c": -52.0}
    got = loc.localize(scan)
    flat = loc.nb_.localize(scan)
    mass = sum(p for s, p in zip(flat.space_ids, flat.posterior, strict=True) if s[1] == got.floor)
    assert got.building_probability == pytest.approx(1.0)
    assert got.floor_probability == pytest.approx(mass)
    assert 0.0 < got.floor_probability < 1.0


def test_encode_and_unfitted() -> None:
    loc = HierarchicalLocalizer()
    with pytest.raises(RuntimeError, match="^HierarchicalLocalizer is not fitted; call fit"):
        loc.localize({"a": -50.0})
    loc.fit(_two_floors())
    cols, rssi = loc.encode({"c": -61.0, "zz": -40.0, "a": -50.0})
    got = dict(zip(cols.tolist(), rssi.tolist(), strict=True))
    assert got == {loc.ap_index_["c"]: -61.0, loc.ap_index_["a"]: -50.0}
