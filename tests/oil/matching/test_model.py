"""The door evidence of ``MatchConfig.door_report``: a door passed without a report.

A fork: start node 0 at (0, 0); east 1 (5, 0) -> 2 (10, 0), node 1 a door; west
3 (-5, 0) -> 4 (-10, 0), no door. The two branches differ only in the door at node 1.
"""

from __future__ import annotations

import numpy as np
import pytest

from oil.matching.model import MatchConfig, MatchModel, Observation
from oil.matching.states import build_state_graph
from oil.matching.tracker import OnlineTracker
from oil.routes.network import RouteNetwork

CFG = MatchConfig(mu_s=1.0)


def fork_network() -> RouteNetwork:
    xy = np.array([[0, 0], [5, 0], [10, 0], [-5, 0], [-10, 0]], float)
    n = len(xy)
    obj = lambda vals: np.array(vals, dtype=object)  # noqa: E731
    return RouteNetwork(
        xy=xy,
        floor=obj(["F1"] * n),
        level=np.zeros(n, int),
        space=obj(["C1"] * n),
        space_type=obj(["CORR"] * n),
        category=obj(["corridor"] * n),
        kind=obj(["interior", "portal", "interior", "interior", "interior"]),
        portal_class=obj([""] * n),
        portal_kind=obj([""] * n),
        door=np.array([False, True, False, False, False]),
        other_space=obj([""] * n),
        edges=np.array([[0, 1], [1, 2], [0, 3], [3, 4]]),
        length=np.full(4, 5.0),
        edge_kind=obj(["horizontal"] * 4),
        role=obj(["intra"] * 4),
        direction=obj([""] * 4),
        floor_diff=np.zeros(4, int),
    )


@pytest.fixture(scope="module")
def fork():
    return build_state_graph(fork_network())


def _edge(g, a: int, b: int) -> int:
    return int(np.flatnonzero(g.is_edge & (g.src_node == a) & (g.dst_node == b))[0])


def _end_odds(g, cfg: MatchConfig, obs: list[Observation]) -> float:
    """log p(at node 2) - log p(at node 4) after ``obs`` from node 0 (forward filter)."""
    tr = OnlineTracker(g, cfg)
    tr.reset(tr.model.prior(start_node=0))
    for o in obs:
        tr._step(o, None)  # the observations as given, no preconditioning
    p = tr.posterior
    return float(np.log(p[g.dst_node == 2].sum()) - np.log(p[g.dst_node == 4].sum()))


def test_walk_term_counts_the_nodes_passed_without_a_report(fork):
    g = fork
    p, alpha = 0.6, CFG.alpha
    on = MatchModel(g, CFG.with_(door_report=p))
    off = MatchModel(g, CFG)
    walk = Observation("walk", 0.0, 10.0)
    with np.errstate(invalid="ignore"):  # -inf - -inf off the walk states
        d = on.log_emission(walk) - off.log_emission(walk)
    other = np.log1p(-p / alpha)  # a node passed, no door there, no spurious report
    # the inner nodes count; the end node waits for the next motion, the start node was
    # the previous motion's end
    assert d[_edge(g, 0, 2)] == pytest.approx(np.log1p(-p))  # through the door
    assert d[_edge(g, 0, 4)] == pytest.approx(other)
    assert d[_edge(g, 0, 1)] == 0.0 and d[_edge(g, 1, 2)] == 0.0  # no inner node
    # the next motion: a stop or turn says the walk's end node was not reported ...
    stop = Observation("stationary", 10.0, 12.0)
    after = on.log_emission(stop, after_walk=True)
    assert after[8 * 1] == pytest.approx(np.log1p(-p) - other)  # every heading
    assert after[8 * 1 + 7] == after[8 * 1] and after[8 * 2] == 0.0
    assert np.isneginf(after[g.is_edge]).all()
    np.testing.assert_array_equal(on.log_emission(stop), off.log_emission(stop))
    np.testing.assert_array_equal(off.log_emission(stop, after_walk=True), off.log_emission(stop))
    # ... and a report there keeps Eq. 8.11's alpha
    door_on = on.log_emission(Observation("door", 0.0, 1.0), after_walk=True)
    assert door_on[8 * 1] == pytest.approx(np.log(alpha)) and door_on[8 * 3] == 0.0
    # the thesis's model has none of it, nor the default
    assert MatchConfig.thesis().door_report is None and MatchConfig().door_report is None


def test_decode_prefers_the_branch_without_an_unreported_door(fork):
    g = fork
    p = 0.6
    walk = [Observation("stationary", 0.0, 1.0), Observation("walk", 1.0, 11.0)]
    assert _end_odds(g, CFG, walk) == pytest.approx(0.0, abs=1e-9)  # Eq. 8.11: a tie
    odds = _end_odds(g, CFG.with_(door_report=p), walk)
    assert odds == pytest.approx(np.log1p(-p) - np.log1p(-p / CFG.alpha), rel=1e-6)
    assert odds < -0.8  # 10 m without a report: the door-free branch, 2.4 : 1
    # the Viterbi path ends there too
    tr = OnlineTracker(g, CFG.with_(door_report=p))
    tr.reset(tr.model.prior(start_node=0))
    for o in walk:
        tr._step(o, None)
    assert int(g.dst_node[tr.best_path()[-1]]) == 4


def test_a_walk_ending_at_a_door_waits_for_the_next_motion(fork):
    g = fork
    p = 0.6
    cfg = CFG.with_(door_report=p)
    walk = [Observation("stationary", 0.0, 1.0), Observation("walk", 1.0, 6.0)]

    def odds(obs):  # log p(at the door node 1) - log p(at its mirror, node 3)
        tr = OnlineTracker(g, cfg)
        tr.reset(tr.model.prior(start_node=0))
        for o in obs:
            tr._step(o, None)
        post = tr.posterior
        return float(np.log(post[g.dst_node == 1].sum()) - np.log(post[g.dst_node == 3].sum()))

    assert odds(walk) == pytest.approx(0.0, abs=1e-9)  # not known yet: a tie
    stop = Observation("stationary", 6.0, 8.0)
    assert odds([*walk, stop]) == pytest.approx(np.log1p(-p) - np.log1p(-p / CFG.alpha), rel=1e-5)
    door = Observation("door", 6.0, 7.5)
    assert odds([*walk, door]) == pytest.approx(np.log(CFG.alpha), rel=1e-5)
    # the tracker scores the stop after the walk the same way (its after_walk)
    tr = OnlineTracker(g, cfg)
    tr.reset(tr.model.prior(start_node=0))
    for o in [*walk, stop]:
        tr._step(o, None)
    sm = tr.smoothed_posteriors()[-1]
    assert np.log(sm[g.dst_node == 1].sum() / sm[g.dst_node == 3].sum()) == pytest.approx(
        np.log1p(-p) - np.log1p(-p / CFG.alpha), rel=1e-5
    )


def test_a_reported_door_keeps_alphas_preference(fork):
    g = fork
    obs = [
        Observation("stationary", 0.0, 1.0),
        Observation("walk", 1.0, 6.0),
        Observation("door", 6.0, 7.5),
        Observation("walk", 7.5, 12.5),
    ]
    base = _end_odds(g, CFG, obs)
    assert base == pytest.approx(np.log(CFG.alpha), rel=1e-6)
    for p in (0.3, 0.6, 0.9):
        assert _end_odds(g, CFG.with_(door_report=p), obs) == pytest.approx(base, rel=1e-6)


def test_door_report_validation():
    for bad in (0.0, 1.0, -0.2):
        with pytest.raises(ValueError, match="door_report"):
            MatchConfig(door_report=bad)
    assert MatchConfig.thesis(door_report=0.5).door_report == 0.5


def test_tracker_scores_a_junction_between_two_walks_as_passed(fork):
    """Two walks in a row meet at a node (the tracker's zero-length stop): passed there
    without a report, so through the door node only by (1 - p) / (1 - p / alpha)."""
    from oil.motion.segmentation import UnitMotion

    g = fork
    p = 0.6
    seq = [
        UnitMotion("Standing,Straight,Flat", 0.0, 1.0, ""),
        UnitMotion("Walking,Straight,Flat", 1.0, 6.0, ""),
        UnitMotion("Walking,Straight,Flat", 6.0, 11.0, ""),
    ]
    odds = {}
    for cfg in (CFG, CFG.with_(door_report=p)):
        tr = OnlineTracker(g, cfg)
        tr.reset(tr.model.prior(start_node=0))
        tr.update(seq)
        tr.flush()
        assert [o.kind for o in tr.observations_] == ["stationary", "walk", "stationary", "walk"]
        post = tr.posterior
        odds[cfg.door_report] = np.log(post[g.dst_node == 2].sum() / post[g.dst_node == 4].sum())
    assert odds[None] == pytest.approx(0.0, abs=1e-6)
    assert odds[p] == pytest.approx(np.log1p(-p) - np.log1p(-p / CFG.alpha), rel=1e-5)
