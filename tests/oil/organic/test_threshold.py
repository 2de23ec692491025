import numpy as np
import pytest

from oil.organic.threshold import (
    PRIOR_90PCT,
    ThresholdTuner,
    labelled_pair_distances,
)


@pytest.mark.parametrize("method", ["kde", "hist"])
def test_d_star_between_gaussians(method):
    rng = np.random.default_rng(0)
    same = rng.normal(8, 2, 4000)
    diff = rng.normal(20, 2, 4000)
    t = ThresholdTuner(method).fit(same, diff)
    assert t.d_star() == pytest.approx(14.0, abs=0.6)
    # a prior favouring H0 moves d* up
    assert t.d_star(PRIOR_90PCT) > t.d_star()


def test_pair_distances_split_by_label():
    v = np.array([[-50.0, -60.0], [-51.0, -61.0], [-80.0, -40.0]])
    same, diff = labelled_pair_distances(v, np.array([0, 0, 1]))
    assert len(same) == 1 and len(diff) == 2
    assert same[0] < diff.min()


def test_unfitted_and_bad_input():
    with pytest.raises(RuntimeError):
        ThresholdTuner().d_star()
    with pytest.raises(ValueError):
        ThresholdTuner("nope").fit([1, 2], [3, 4])
