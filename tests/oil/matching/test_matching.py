"""State graph, models, tracker and hard EM on the tiny network of conftest.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from oil.matching.model import (
    MatchConfig,
    MatchModel,
    Observation,
    observations_from_motions,
    precondition,
    quantise_turn,
)
from oil.matching.states import (
    StateGraph,
    StateParams,
    build_state_graph,
    cached_state_graph,
    express_edges,
    network_key,
)
from oil.matching.tracker import OnlineTracker, TrajectoryMatcher
from oil.motion.segmentation import UnitMotion

CFG = MatchConfig(mu_s=1.0, mu_s_bounds=(0.5, 2.0))


def motions(*items: tuple[str, float, float | None]) -> list[UnitMotion]:
    out, t = [], 0.0
    for label, dur, yaw in items:
        out.append(UnitMotion(label, t, t + dur, "", yaw))
        t += dur
    return out


def test_express_edge_and_state_counts(tiny_net, tiny_graph):
    assert express_edges(tiny_net) == [([0, 1, 2], 10.0)]  # 0-1-2 is straight, 1-2-3 is not
    g = tiny_graph
    assert g.summary()["node_states"] == 6 * 8
    assert g.summary()["edge_states"] == 2 * (5 + 1)
    e = np.flatnonzero(g.is_edge & g.express)
    assert sorted(zip(g.src_node[e].tolist(), g.dst_node[e].tolist(), strict=True)) == [
        (0, 2),
        (2, 0),
    ]
    up = np.flatnonzero(g.vkind == "stair")
    assert dict(zip(g.src_node[up].tolist(), g.floor_diff[up].tolist(), strict=True)) == {
        0: 1,
        4: -1,
    }
    assert np.isnan(g.heading[up]).all()
    # node 1 (degree 2) has the most moves: 8 node-states + edges leaving... from a node-state
    # on node 0: 8 node-states + 0->1, 0->2 (express), 0->4 (stairs) = 11
    assert g.zeta == 11


def test_moves_follow_the_thesis_reachability(tiny_net, tiny_graph):
    g = tiny_graph
    s = 8 * 1 + 0  # node-state on node 1, heading east
    dst = g.move_dst[g.move_src == s]
    assert set(g.node[dst[~g.is_edge[dst]]].tolist()) == {1}
    assert sorted(g.dst_node[dst[g.is_edge[dst]]].tolist()) == [0, 2]
    e01 = np.flatnonzero(g.is_edge & (g.src_node == 0) & (g.dst_node == 1))[0]
    dst = g.move_dst[g.move_src == e01]
    # edge 0->1 -> node-states on 1 only (the thesis's moves)
    assert set(g.node[dst].tolist()) == {1} and not g.has_continuation
    # with continuation: also edge 1->2 (not back to 0: monotonicity)
    gc = build_state_graph(tiny_net, StateParams(continuation=True))
    e01 = np.flatnonzero(gc.is_edge & (gc.src_node == 0) & (gc.dst_node == 1))[0]
    dst = gc.move_dst[gc.move_src == e01]
    assert [(gc.src_node[d], gc.dst_node[d]) for d in dst[gc.is_edge[dst]]] == [(1, 2)]


def test_state_graph_roundtrip_and_cache(tiny_net, tiny_graph, tmp_path):
    p = tiny_graph.save(tmp_path / "g.npz")
    g2 = StateGraph.load(p)
    assert g2.n_states == tiny_graph.n_states and g2.key == tiny_graph.key
    np.testing.assert_array_equal(g2.move_psi, tiny_graph.move_psi)
    assert g2.floor.tolist() == tiny_graph.floor.tolist()
    c1 = cached_state_graph(tiny_net, tmp_path)
    assert (tmp_path / f"states-{network_key(tiny_net)}.npz").exists()
    c2 = cached_state_graph(tiny_net, tmp_path)
    np.testing.assert_array_equal(c1.move_src, c2.move_src)


@pytest.mark.parametrize("keep", [0, 10, 0.5])
def test_a_damaged_cached_state_graph_is_built_again(tiny_net, tmp_path, keep):
    # a truncated states-*.npz raised zipfile.BadZipFile / EOFError on every start
    good = cached_state_graph(tiny_net, tmp_path)
    path = tmp_path / f"states-{network_key(tiny_net)}.npz"
    data = path.read_bytes()
    path.write_bytes(data[: int(keep * len(data)) if isinstance(keep, float) else keep])
    again = cached_state_graph(tiny_net, tmp_path)
    np.testing.assert_array_equal(again.move_src, good.move_src)
    assert path.read_bytes() == data  # and saved whole again


def test_config_validation():
    with pytest.raises(ValueError, match="sigma_a"):
        MatchConfig(sigma_a=0)
    with pytest.raises(ValueError, match="alpha"):
        MatchConfig(alpha=0.5)
    with pytest.raises(ValueError, match="mu_s"):
        MatchConfig(mu_s=3.0)
    assert MatchConfig().sigma_d_min == pytest.approx(0.9144)  # 3 ft, Eq. 8.8


def test_turn_quantisation():
    assert [quantise_turn(np.radians(d)) for d in (0, 40, 95, -100, 170, -180, 230)] == [
        0,
        1,
        2,
        -2,
        4,
        4,
        -3,
    ]


def test_precondition_flights_lifts_and_long_walks():
    raw = observations_from_motions(
        motions(
            ("Walking,Straight,StairUp", 5.0, None),
            ("Walking,LeftTurn,StairUp", 1.5, 180.0),
            ("Walking,Straight,StairUp", 5.0, None),
            ("Standing,Straight,ElevatorUp", 2.0, None),  # too short: stationary
            ("Standing,Straight,Flat", 3.0, None),
            ("Walking,Straight,Flat", 40.0, None),
            ("Walking,RightTurn,Flat", 1.0, -85.0),
        )
    )
    out = precondition(raw, CFG)
    assert [o.kind for o in out] == ["stair", "stationary", "walk", "walk", "walk", "turn"]
    assert out[0].duration_s == pytest.approx(11.5) and out[0].vdir == 1
    assert out[1].duration_s == pytest.approx(5.0)  # the short ride joined the stop
    assert [round(o.duration_s, 3) for o in out[2:5]] == [13.333] * 3  # 40 s split in 3
    assert out[-1].turn_q == -2


def test_emissions_and_transitions_values(tiny_graph):
    g = tiny_graph
    m = MatchModel(g, CFG)
    walk = Observation("walk", 0.0, 10.0)
    e = m.log_emission(walk)
    assert np.isneginf(e[~g.is_edge]).all()  # Eq. 8.9: walks only on edge-states
    sigma_d = 0.3 * 10  # Eq. 8.8: max(sigma_s dt, 0.91)
    lengths = g.length[g.is_edge & (g.vkind == "")]
    np.testing.assert_allclose(
        e[g.is_edge & (g.vkind == "")], -((lengths - 10.0) ** 2) / (2 * sigma_d**2)
    )
    assert np.isneginf(e[g.vkind == "stair"]).all()
    door = m.log_emission(Observation("door", 0.0, 1.0))
    assert door[8 * 3] == pytest.approx(np.log(20.0))  # Eq. 8.11 on the door node
    assert door[8 * 1] == 0.0 and np.isneginf(door[g.is_edge]).all()
    # Eqs. 8.3-8.4: from node 0 heading east (h=0) onto edge 0->1 (east): 1/zeta;
    # from heading north (h=2): discounted by exp(-(pi/2)^2 / sigma_a^2)
    tr = m.transitions(walk)
    dense = tr.prob_t.T.toarray()
    e01 = np.flatnonzero(g.is_edge & (g.src_node == 0) & (g.dst_node == 1))[0]
    assert dense[0, e01] == pytest.approx(1 / 11)
    assert dense[2, e01] == pytest.approx(np.exp(-((np.pi / 2) ** 2) / 0.49) / 11)
    assert dense.sum(1).max() <= 1 + 1e-12  # the rest goes to the dead end (Eq. 8.5)
    up = m.transitions(Observation("stair", 0.0, 11.0, vdir=1)).prob_t.T.toarray()
    s_up = np.flatnonzero(g.vkind == "stair")
    s_up = s_up[g.floor_diff[s_up] == 1][0]
    assert up[:, s_up].max() == pytest.approx(1.0)  # Eq. 8.10 with eta = 1
    assert up.sum() == pytest.approx(up[:, s_up].sum())  # only the up stair is reachable


def test_emissions_in_float32_are_the_float64_values_rounded(tiny_graph):
    """numpy's online step asks the model for float32 emissions: the same values as the
    float64 ones, rounded, for every kind (walks with and without an absolute heading)."""
    obs = [
        Observation("walk", 0.0, 10.0),
        Observation("walk", 0.0, 4.0, heading=1.2),
        Observation("stationary", 0.0, 1.0),
        Observation("turn", 0.0, 1.0, turn_q=2),
        Observation("door", 0.0, 1.0),
        Observation("stair", 0.0, 11.0, vdir=1),
        Observation("stair", 0.0, 11.0, vdir=-1, spiral=1),
        Observation("lift", 0.0, 20.0, vdir=1),
    ]
    for cfg in (CFG, CFG.with_(heading_sigma=0.5)):
        m = MatchModel(tiny_graph, cfg)
        for o in obs:
            e64, e32 = m.log_emission(o), m.log_emission(o, dtype=np.float32)
            assert e64.dtype == np.float64 and e32.dtype == np.float32
            np.testing.assert_array_equal(e32, e64.astype(np.float32))


def test_tracker_recovers_the_l_path(tiny_graph):
    tr = OnlineTracker(tiny_graph, CFG)
    seq = motions(
        ("Standing,Straight,Flat", 2.0, None),
        ("Walking,Straight,Flat", 10.0, None),
        ("Walking,LeftTurn,Flat", 1.0, 90.0),
        ("Walking,Straight,Flat", 4.0, None),
        ("DoorOpen", 1.5, None),
    )
    for m in seq[:-1]:
        tr.update(m)
    est = tr.update(seq[-1])  # a door opening is committed at once
    assert (est.x, est.y, est.floor) == (10.0, 4.0, "F1")
    g = tiny_graph
    states = tr.best_path()
    assert [int(g.dst_node[s]) for s in states] == [0, 0, 2, 2, 3, 3]
    assert [o.kind for o in tr.observations_] == ["stationary", "walk", "turn", "walk", "door"]
    assert g.express[states[2]]  # 0 -> 2 in one walk: the express edge
    traj = tr.trajectory(3.0)
    assert traj.t[1] - traj.t[0] == pytest.approx(1 / 3)
    k = np.searchsorted(traj.t, 7.0)  # mid-walk: 5 m along the express edge
    assert traj.x[k] == pytest.approx(5.0, abs=0.35) and traj.y[k] == 0.0
    assert traj.probability.max() <= 1.0 and traj.probability[-1] > 0.5
    gj = traj.to_geojson()
    assert gj["features"][0]["geometry"]["type"] == "LineString"
    assert gj["features"][0]["properties"]["floor"] == "F1"


def test_tracker_stairs_and_priors(tiny_graph):
    seq = motions(
        ("Standing,Straight,Flat", 2.0, None),
        ("Walking,Straight,StairUp", 11.0, None),
        ("Walking,Straight,Flat", 6.0, None),
    )
    tr = OnlineTracker(tiny_graph, CFG)
    tr.update(seq)
    est = tr.flush()
    assert (est.x, est.y, est.floor) == (6.0, 0.0, "F2")
    # stairs then a walk: a zero-length stop at the landing joins the two edge motions
    assert [o.kind for o in tr.observations_] == ["stationary", "stair", "stationary", "walk"]
    assert tr.observations_[2].duration_s == 0.0
    m = tr.model
    p = np.exp(m.prior(floor="F2"))
    assert p[tiny_graph.floor != "F2"].sum() == 0 and p.sum() == pytest.approx(1)
    tr.reset(m.prior(floor="F2"))  # a wrong prior: from F2 there are no stairs up
    tr.update(seq)
    est = tr.flush()  # lost at the stairs, restarted from the uniform prior
    assert tr.recoveries_ == 1 and not tr.lost
    assert (est.x, est.y, est.floor) == (6.0, 0.0, "F2")
    states = tr.best_path()
    assert len(states) == len(tr.observations_) + 1
    assert tiny_graph.floor[states[1]] == "F2"  # the first segment stayed on F2
    assert tiny_graph.vkind[states[2]] == "stair"
    assert tr.smoothed_posteriors().shape == (len(states), tiny_graph.n_states)
    # an external per-step factor (the WiFi hook) moves the estimate
    tr.reset()
    extra = np.where(tiny_graph.dst_node == 1, 0.0, -5.0)
    est = tr.update(motions(("Standing,Straight,Flat", 2.0, None))[0], extra_log_emis=extra)
    est = tr.flush()
    assert est.x == 5.0


def test_hard_em_learns_walking_speed(tiny_graph):
    # true speed 1.2 m/s: 10 m in 8.33 s, 4 m in 3.33 s
    seq = motions(
        ("Standing,Straight,Flat", 2.0, None),
        ("Walking,Straight,Flat", 10 / 1.2, None),
        ("Walking,LeftTurn,Flat", 1.0, 90.0),
        ("Walking,Straight,Flat", 4 / 1.2, None),
        ("Standing,Straight,Flat", 2.0, None),
    )
    m = TrajectoryMatcher(tiny_graph, CFG).fit([seq, seq])
    assert m.mu_s_ == pytest.approx(1.2, abs=1e-6)
    assert m.mu_s_history_[0] == 1.0 and m.n_iter_ >= 2
    bounded = TrajectoryMatcher(tiny_graph, CFG.with_(mu_s_bounds=(0.5, 1.1))).fit([seq])
    assert bounded.mu_s_ == 1.1


def test_landing_reach(tiny_net):
    # node 1 is 5 m from the stair landing (node 0): reached with a 6 m reach only
    near = build_state_graph(tiny_net, StateParams(landing_reach_m=6.0))
    up = np.flatnonzero((near.vkind == "stair") & (near.floor_diff == 1))[0]
    assert set(near.node[near.move_src[near.move_dst == up]].tolist()) == {0, 1}
    far = build_state_graph(tiny_net)
    up = np.flatnonzero((far.vkind == "stair") & (far.floor_diff == 1))[0]
    assert set(far.node[far.move_src[far.move_dst == up]].tolist()) == {0}
    pairs = np.column_stack([near.move_src, near.move_dst])
    assert len(np.unique(pairs, axis=0)) == len(pairs)


def test_two_writers_of_one_state_graph_both_keep_it(tiny_net, tmp_path, monkeypatch):
    # Another process builds and saves the same graph while this one is saving: with one
    # shared temporary name, its replace took our file and ours raised FileNotFoundError.
    from oil.matching.states import StateGraph

    save, other_done = StateGraph.save, []

    def save_then_the_other_process_finishes(self, path):
        out = save(self, path)
        if not other_done:
            other_done.append(None)  # the other process's own save is a plain one
            other_done[0] = cached_state_graph(tiny_net, tmp_path)
        return out

    monkeypatch.setattr(StateGraph, "save", save_then_the_other_process_finishes)
    g = cached_state_graph(tiny_net, tmp_path)
    np.testing.assert_array_equal(g.move_src, other_done[0].move_src)
    assert [p.name for p in tmp_path.iterdir()] == [f"states-{network_key(tiny_net)}.npz"]


def test_a_state_graph_that_cannot_be_saved_is_built_all_the_same(tiny_net, tmp_path, monkeypatch):
    import errno

    from oil.matching.states import StateGraph

    def full(self, path):
        Path(path).write_bytes(b"PK\x03\x04 half")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(StateGraph, "save", full)
    assert cached_state_graph(tiny_net, tmp_path).n_states > 0  # raised OSError
    assert list(tmp_path.iterdir()) == []  # no half file left behind
