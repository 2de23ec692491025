"""fit_to_fingerprints: per-model Eq. 4.4 onto the pooled (fingerprint) scale."""

from __future__ import annotations

import numpy as np
import pytest

from oil.localize.calibration import fit_to_fingerprints


def _grid(seed: int = 0, n_loc: int = 6, n_ap: int = 8) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-95, -40, size=(n_loc, n_ap))


def test_held_back_model_recovers_a_known_linear_transform():
    truth = _grid()
    ones = np.ones_like(truth)
    raw = (truth - 4.0) / 0.9  # the phone reads s_raw; the fingerprints s = 0.9 s_raw + 4
    cal = fit_to_fingerprints(truth, ones, {"P": (raw, ones)}, in_pool=False, slope=True)
    c = cal.transforms_["P"]
    assert c.beta == pytest.approx(0.9) and c.alpha == pytest.approx(4.0)
    assert cal.pairs_ == {"P": truth.size} and cal.uncalibrated_ == []
    np.testing.assert_allclose(cal.transform(raw, "P"), truth)
    off = fit_to_fingerprints(truth, ones, {"P": (truth - 7.0, ones)}, in_pool=False)
    assert off.transforms_["P"].beta == 1.0
    assert off.transforms_["P"].alpha == pytest.approx(7.0)


def test_two_pooled_models_meet_at_their_mix():
    x = _grid(1)
    ones = np.ones_like(x)
    a, b = x, x + 6.0  # B reads 6 dB stronger; the fingerprints hold both equally
    cal = fit_to_fingerprints(a + b, 2 * ones, {"A": (a, ones), "B": (b, ones)})
    ta, tb = cal.transforms_["A"], cal.transforms_["B"]
    assert ta.alpha == pytest.approx(3.0) and tb.alpha == pytest.approx(-3.0)
    np.testing.assert_allclose(cal.transform(a, "A"), cal.transform(b, "B"))


def test_alone_too_little_overlap_and_far_pairs_keep_the_identity():
    x = _grid(2)
    ones, zero = np.ones_like(x), np.zeros_like(x)
    # "A" alone in the pool: no other model's readings anywhere -> no pairs.
    cal = fit_to_fingerprints(x, ones, {"A": (x, ones)})
    assert cal.pairs_ == {"A": 0} and cal.uncalibrated_ == ["A"]
    assert cal.transform(np.array([-50.0]), "A")[0] == -50.0
    # Only 5 overlapping pairs (< min_pairs): identity, but the count is reported.
    few = zero.copy()
    few.flat[:5] = 1
    cal = fit_to_fingerprints(x, ones, {"B": ((x - 3) * few, few)}, in_pool=False)
    assert cal.pairs_ == {"B": 5} and "B" not in cal.transforms_
    # Pairs more than 20 dB apart are excluded (Eq. 4.4's rule).
    far = x - 25.0
    cal = fit_to_fingerprints(x, ones, {"C": (far, ones)}, in_pool=False)
    assert cal.pairs_ == {"C": 0}
    doc = cal.to_dict()
    assert doc["reference"] == "fingerprints" and doc["transforms"] == {}
