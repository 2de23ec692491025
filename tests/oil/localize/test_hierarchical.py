"""HierarchicalLocalizer: building, then floor, then space by naive Bayes."""

import numpy as np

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
