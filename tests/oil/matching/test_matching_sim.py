"""The 5(a) simulator and evaluation on a small generated building (a few walks)."""

from __future__ import annotations

import numpy as np
import pytest

from oil.eval.matching_sim import SimConfig, evaluate, simulate_walks
from oil.routes.build import build_route_network
from oil.sim.building import generate_office_building


@pytest.fixture(scope="module")
def small_net():
    b = generate_office_building(seed=1, floors=2, rooms_per_side=3, stairwells=2)
    return build_route_network(b)


def test_walks_have_truth_and_vertical_share(small_net):
    walks = simulate_walks(small_net, 4, seed=2, cfg=SimConfig(duration_s=60.0))
    assert sum(w.vertical for w in walks) >= 3  # ceil(0.75 * 4)
    for w in walks:
        assert len(w.truth_t) == len(w.truth_xy) == len(w.truth_level)
        assert np.all(np.diff(w.truth_t) > 0)
        starts = [m.start_s for m in w.motions]
        assert starts == sorted(starts) and w.motions[-1].end_s <= w.truth_t[-1] + 1.0
        if w.vertical:
            assert len(np.unique(w.truth_level)) == 2


def test_evaluate_small(small_net):
    out = evaluate(small_net, n_walks=2, seed=0, sim=SimConfig(duration_s=30.0))
    for key in (
        "error_median_by_time",
        "time_to_5m_s",
        "time_to_5m_known_floor_s",
        "share_below_5m_at_120s",
        "per_motion_ms",
    ):
        assert key in out
    assert len(out["error_median_by_time"]) == len(out["grid_s"]) == 121
    assert out["error_median_by_time"][0] is None  # no estimate before the first motion
    assert out["n_walks"] == 2 and out["per_motion_ms"]["median"] > 0
