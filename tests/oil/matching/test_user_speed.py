"""The user's walking speed learned with the path (Eq. 8.12 over a grid of speeds)."""

from __future__ import annotations

import numpy as np
import pytest

from oil.eval.matching_sim import SimMotion
from oil.matching.model import MatchConfig
from oil.matching.tracker import OnlineTracker
from oil.matching.user_speed import UserSpeedTracker, make_tracker

GRID = (0.8, 1.0, 1.3, 1.6)


def _feed(tr, motions):
    for m in motions:
        tr.update(m)
    return tr.flush()


def _corridor_walk(speed: float) -> list[SimMotion]:
    """Node 0 -> node 2 (10 m east), left turn, -> door 3 (4 m north), at ``speed``."""
    return [
        SimMotion("Standing,Straight,Flat", 0.0, 2.0, ""),
        SimMotion("Walking,Straight,Flat", 2.0, 2.0 + 10.0 / speed, ""),
        SimMotion("Walking,LeftTurn,Flat", 2.0 + 10.0 / speed, 3.0 + 10.0 / speed, "", 90.0),
        SimMotion("Walking,Straight,Flat", 3.0 + 10.0 / speed, 3.0 + 14.0 / speed, ""),
    ]


def test_config_validates_the_grid():
    with pytest.raises(ValueError, match="within mu_s_bounds"):
        MatchConfig(speed_grid=(0.5, 1.3))
    with pytest.raises(ValueError):
        MatchConfig(speed_grid=(1.3,), speed_grid_sigma_s=0.0)


def test_one_speed_is_the_plain_tracker(tiny_graph):
    """A grid of mu_s alone, with the population's sigma_s, reproduces OnlineTracker."""
    cfg = MatchConfig(speed_grid=(1.33,), speed_grid_sigma_s=0.3)
    grid, plain = UserSpeedTracker(tiny_graph, cfg), OnlineTracker(tiny_graph)
    motions = _corridor_walk(1.33)
    _feed(grid, motions), _feed(plain, motions)
    np.testing.assert_array_equal(grid.best_path(), plain.best_path())
    assert grid.best.viterbi_score == pytest.approx(plain.viterbi_score)
    np.testing.assert_allclose(grid.posterior, plain.posterior)


@pytest.mark.parametrize("speed", [0.8, 1.6])
def test_the_users_speed_is_learned_with_the_path(tiny_graph, speed):
    tr = UserSpeedTracker(tiny_graph, MatchConfig(speed_grid=GRID))
    tr.reset(tr.trackers[0].model.prior(start_node=0))
    _feed(tr, _corridor_walk(speed))
    assert tr.mu_s_ == speed
    # the chosen speed's Viterbi score is the best joint score (Eq. 8.12)
    assert tr.best.viterbi_score == pytest.approx(float(np.max(tr.scores)))
    g = tiny_graph
    assert g.dst_node[tr.best_path()[-1]] == 3  # at the door
    assert tr.n_steps == len(tr.observations_) and not tr.lost


def test_viterbi_score_is_the_decoders(tiny_graph):
    tr = OnlineTracker(tiny_graph)
    _feed(tr, _corridor_walk(1.33))
    assert tr.viterbi_score == pytest.approx(tr._dec.best_path().log_score)


def test_make_tracker_follows_the_config(tiny_graph):
    assert isinstance(make_tracker(tiny_graph), OnlineTracker)
    tr = make_tracker(tiny_graph, MatchConfig(speed_grid=GRID))
    assert isinstance(tr, UserSpeedTracker) and tr.speeds == GRID
    assert all(t.config.sigma_s == 0.12 for t in tr.trackers)


def test_the_evaluation_runs_the_speed_grid():
    from oil.eval.matching_sim import SimConfig, evaluate
    from oil.routes.build import build_route_network
    from oil.sim.building import generate_office_building

    net = build_route_network(generate_office_building(seed=1, floors=2, rooms_per_side=1))
    cfg = MatchConfig(speed_grid=(1.1, 1.4))
    out = evaluate(net, n_walks=2, sim=SimConfig(duration_s=30.0), config=cfg)
    assert tuple(out["config"]["speed_grid"]) == (1.1, 1.4)
    assert out["n_walks"] == 2 and len(out["error_median_by_time"]) == 121
