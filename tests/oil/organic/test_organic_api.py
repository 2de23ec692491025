"""Exact values of the organic core's smaller public pieces: the Voronoi state round trip,
decisions as dicts, bind subsets, neighbour graphs, the d* tuner's report."""

from __future__ import annotations

import numpy as np
import pytest

from oil.organic.bind_filter import BindFilter, Binds, Decision
from oil.organic.bind_store import building_neighbours, neighbour_graph
from oil.organic.threshold import ThresholdTuner, labelled_pair_distances
from oil.organic.voronoi import NO_SITE, VoronoiFloor

LINE = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [10.0, 0.0]])


def _line() -> VoronoiFloor:
    return VoronoiFloor(LINE, list("abcde"))


# --------------------------------------------------------------------------- Voronoi


def test_voronoi_state_round_trip_is_exact():
    v = _line()
    v.set_bound(["a", "d"])
    state = v.to_state()
    assert state == {
        "bound": ["a", "d"],
        "site": {"a": "a", "b": "a", "c": "d", "d": "d", "e": "d"},
    }
    w = VoronoiFloor.from_state(LINE, list("abcde"), state)
    np.testing.assert_array_equal(w.owner, [0, 0, 3, 3, 3])
    np.testing.assert_array_equal(w.bound, [True, False, False, True, False])
    np.testing.assert_allclose(w.dist2, [0, 1, 1, 0, 49])
    assert {k: m.tolist() for k, m in w.members.items()} == {0: [0, 1], 3: [2, 3, 4]}
    assert w.reach2.tolist() == [1.0, 0, 0, 49.0, 0]
    assert w.version == 0 and {**w.to_dict(), "version": 2} == v.to_dict()
    # the rebuilt diagram keeps updating exactly
    w.remove_site("d")
    assert w.owner.tolist() == [0] * 5 and w.r("a") == pytest.approx(10.0)


@pytest.mark.parametrize(
    "state",
    [
        {"bound": ["a", "d"], "site": {"a": "a", "b": "a", "c": "d", "d": "d"}},  # missing e
        {"bound": ["a", "d"], "site": dict.fromkeys("abcde", "c")},  # c is not bound
        {"bound": ["a", "d"], "site": dict.fromkeys("abcde", "zz")},  # unknown site
        {"bound": ["a", "d", "nope"], "site": {}},  # another plan
    ],
)
def test_voronoi_from_inconsistent_state_recomputes_from_the_bound_set(state):
    w = VoronoiFloor.from_state(LINE, list("abcde"), state)
    assert w.owner.tolist() == [0, 0, 3, 3, 3]
    assert w.to_state()["bound"] == ["a", "d"]


def test_voronoi_from_empty_state_and_unbound_owners():
    w = VoronoiFloor.from_state(LINE, list("abcde"), None)
    assert w.owner.tolist() == [NO_SITE] * 5 and not w.bound.any()
    w = VoronoiFloor.from_state(LINE, list("abcde"), {"bound": [], "site": dict.fromkeys("abcde")})
    assert w.owner.tolist() == [NO_SITE] * 5 and w.members == {}
    # nothing bound but owners given: recomputed (no owners)
    w = VoronoiFloor.from_state(
        LINE, list("abcde"), {"bound": [], "site": dict.fromkeys("abcde", "a")}
    )
    assert w.owner.tolist() == [NO_SITE] * 5


def test_voronoi_set_bound_adds_and_removes():
    v = _line()
    v.set_bound(["a", "e"])
    assert v.owner.tolist() == [0, 0, 0, 0, 4] and v.version == 2
    v.set_bound([1, "d"])  # by index or name
    assert v.bound.tolist() == [False, True, False, True, False]
    assert v.owner.tolist() == [1, 1, 1, 3, 3]
    assert v.coverage == pytest.approx(0.4)
    v.set_bound([])
    assert v.owner.tolist() == [NO_SITE] * 5 and v.coverage == 0.0


def test_voronoi_to_dict_exact():
    v = _line()
    v.set_bound(["a", "d"])
    assert v.to_dict() == {
        "version": 2,
        "coverage": pytest.approx(0.4),
        "n_spaces": 5,
        "sites": {
            "a": {"n": 1, "r": 1.0, "centroid": [0.0, 0.0], "unbound": ["b"]},
            "d": {"n": 2, "r": 7.0, "centroid": [3.0, 0.0], "unbound": ["c", "e"]},
        },
    }
    assert v.cell("b").tolist() == [] and v.n("b") == 0 and v.r("b") == 0.0
    assert v.unbound_in_cell("d").tolist() == [2, 4]  # nearest first
    assert VoronoiFloor(np.zeros((0, 2))).coverage == 0.0


def test_voronoi_from_bound_ignores_unknown_names():
    v = VoronoiFloor.from_bound(LINE, list("abcde"), ["e", "zz", 0])
    assert v.bound.tolist() == [True, False, False, False, True]
    assert v.owner.tolist() == [0, 0, 0, 0, 4]
    with pytest.raises(ValueError, match="one name"):
        VoronoiFloor(LINE, list("abc"))


# --------------------------------------------------------------------------- binds, decisions


def test_binds_subset_and_concat_keep_rows_and_metadata():
    b = Binds(("x", "y", "z"), np.arange(6.0).reshape(3, 2), ("u1", "u2", "u3"), ("d1", "d2", "d3"))
    s = b.subset(np.array([True, False, True]))
    assert s.ids == ("x", "z") and s.users == ("u1", "u3") and s.devices == ("d1", "d3")
    np.testing.assert_array_equal(s.vectors, [[0, 1], [4, 5]])
    bare = Binds(("p",), np.array([[7.0, 8.0]])).subset(np.array([True]))
    assert bare.users == () and bare.devices == ()
    both = Binds.concat([s, Binds.empty(2), bare], 2)
    assert both.ids == ("x", "z", "p") and both.vectors.shape == (3, 2)
    assert len(Binds.concat([], 4)) == 0
    with pytest.raises(ValueError, match="2 ids but 3 vectors"):
        Binds(("a", "b"), np.zeros((3, 2)))


def test_decision_to_dict_and_statuses():
    d = Decision(
        "A",
        (1, 2, 3),
        np.array([True, False, True]),
        np.array([0, 1, 0]),
        0,
        "eq3.4",
        np.array([1.5, 9.0]),
    )
    assert d.statuses() == {1: "accepted", 2: "rejected", 3: "accepted"}
    assert d.to_dict() == {
        "space": "A",
        "statuses": {"1": "accepted", "2": "rejected", "3": "accepted"},
        "clusters": {"1": 0, "2": 1, "3": 0},
        "chosen": 0,
        "reason": "eq3.4",
        "scores": [1.5, 9.0],
    }


def test_contrast_decision_fields():
    a = np.array([[-45.0, -60.0, -75.0]])
    f = BindFilter(method="contrast")
    far = Binds(("c",), a - 20.0)
    d = f.examine("A", Binds(("b1", "b2"), np.vstack([a, a + 5.0])), {"N": far}, Binds(("k",), a))
    assert (d.space, d.ids, d.chosen, d.reason) == ("A", ("b1", "b2"), 0, "contrast")
    # each bind's best local match is the other (5 dB); b1 also matches the context exactly
    assert d.scores.tolist() == pytest.approx([5.0, 0.0])
    assert d.accepted.tolist() == [False, True] and d.labels.tolist() == [1, 0]
    alone = f.examine("A", Binds(("b",), a), {}, None)
    assert (alone.reason, alone.accepted.tolist(), alone.scores.tolist()) == (
        "no-information",
        [True],
        [0.0],
    )
    empty = f.examine("A", Binds.empty(3), {})
    assert (empty.reason, empty.chosen, empty.ids) == ("empty", None, ())


@pytest.mark.parametrize("k, scores", [(1, [8.0, 0.0]), (2, [6.0, 0.0]), (3, [1.0, 0.0])])
def test_contrast_local_binds_counts_own_binds_exactly(k, scores):
    # b1 = a matches the context exactly; locally it has b2 (8 dB), N1 (6 dB) and N2 (1 dB).
    # The space's own other bind counts (have = 1): K = 1 uses no neighbour, K = 2 only N1
    # (have 2 >= 2), K = 3 both. b2's best local match is as good as its best anywhere.
    a = np.array([[-45.0, -60.0, -75.0]])
    own = Binds(("b1", "b2"), np.vstack([a, a + 8.0]))
    nbrs = {"N1": Binds(("n1",), a + 6.0), "N2": Binds(("n2",), a + 1.0)}
    f = BindFilter(method="contrast", local_binds=k)
    assert f.examine("A", own, nbrs, Binds(("k",), a)).scores.tolist() == pytest.approx(scores)


# --------------------------------------------------------------------------- neighbours


def test_neighbour_graph_orders_nearest_first_and_adds_links_both_ways():
    g = neighbour_graph(
        {"a": (0, 0), "b": (3, 0), "c": (1, 0), "d": (20, 0), "e": (0, 1)},
        {"a": 0, "b": 0, "c": 0, "d": 0, "e": 1},
        radius=3,
        links=[("a", "d"), ("a", "e"), ("a", "a"), ("a", "zz"), ("a", "b")],
    )
    assert g == {
        "a": ("c", "e", "b", "d"),  # link e at 1 m, b at 3 m (radius, inclusive), d at 20 m
        "b": ("c", "a"),
        "c": ("a", "b"),
        "d": ("a",),
        "e": ("a",),
    }


def test_building_neighbours_of_the_tiny_building(tiny_building):
    g = building_neighbours(tiny_building, radius=5.0)
    assert g == {
        "1-A": ("1-B", "1-CORR"),  # B 4 m, the corridor 5 m (the radius, inclusive)
        "1-B": ("1-CORR", "1-A", "1-C"),
        "1-C": ("1-B", "1-STAIR", "1-CORR"),
        "1-CORR": ("1-B", "1-A", "1-C", "1-STAIR"),  # the stair 7 m away: by its portal
        "1-STAIR": ("1-C", "1-CORR"),  # not 2-STAIR: vertical portals do not count
        "2-HALL": (),
        "2-STAIR": ("2-AP",),
        "2-AP": ("2-STAIR",),
    }


# --------------------------------------------------------------------------- d* tuner


def test_threshold_report_and_pair_distances_exact():
    v = np.array([[-50.0, -60.0], [-52.0, -60.0], [-80.0, -40.0], [-50.0, -66.0]])
    same, diff = labelled_pair_distances(v, np.array([0, 0, 1, 2]), groups=np.array([0, 0, 0, 1]))
    # same: (0, 1) = sqrt(4 / 2); different, same group: (0, 2), (1, 2)
    np.testing.assert_allclose(same, [np.sqrt(2.0)])
    np.testing.assert_allclose(diff, [np.sqrt((900 + 400) / 2), np.sqrt((784 + 400) / 2)])
    all_diff = labelled_pair_distances(v, np.array([0, 0, 1, 2]))[1]
    assert len(all_diff) == 5
    sub = labelled_pair_distances(v, np.array([0, 0, 1, 2]), max_pairs=2, seed=1)[1]
    assert len(sub) == 2 and set(sub) <= set(all_diff)
    rng = np.random.default_rng(0)
    t = ThresholdTuner("hist", bin_width=1.0).fit(rng.normal(8, 1, 500), rng.normal(20, 1, 700))
    assert t.grid_[0] == 0.0 and t.grid_[1] == 1.0
    r = t.report()
    assert (r["method"], r["n_same_pairs"], r["n_different_pairs"]) == ("hist", 500, 700)
    assert r["d_star_equal_priors"] == pytest.approx(t.d_star(0.5))
    assert r["d_star_90pct_correct"] == pytest.approx(t.d_star(0.81))
    assert 10.0 < r["d_star_equal_priors"] < 18.0
    assert r["thesis"] == {"d_star_equal_priors": 12.0, "d_star_90pct_correct": 15.0}
    assert ThresholdTuner().bin_width == 0.5 and ThresholdTuner().method == "kde"
    with pytest.raises(ValueError, match="two distances"):
        ThresholdTuner().fit([1.0], [2.0, 3.0])


def test_kth_smallest_per_row():
    from oil.organic.bind_filter import _kth_smallest

    rng = np.random.default_rng(0)
    d = np.vstack([rng.permutation(10).astype(float) for _ in range(20)])
    for k in (1, 2, 3, 7, 10, 15):  # k past the row length is clipped to the largest
        np.testing.assert_array_equal(_kth_smallest(d, k), np.sort(d, axis=1)[:, min(k, 10) - 1])
    np.testing.assert_array_equal(_kth_smallest(np.array([[3.0], [1.0]]), 1), [3.0, 1.0])
    np.testing.assert_array_equal(_kth_smallest(np.zeros((2, 0)), 1), [np.inf, np.inf])


def test_store_reclassify_only_the_given_spaces():
    a = np.array([-45.0, -60.0, -75.0, -100.0])
    b = np.array([-100.0, -100.0, -80.0, -50.0])
    from oil.organic.bind_store import BindStore

    lazy = BindStore(BindFilter(max_reexamine=0), {"A": ("N",), "N": ("A",)}, 4)
    lazy.add("A", 1, b)
    lazy.add("A", 2, a)
    lazy.add("N", 3, a + 1)
    assert lazy.reclassify(["N"]) == 0 and lazy.status(1) == "accepted"
    assert lazy.reclassify(["A"]) == 1 and lazy.status(1) == "rejected"


def test_average_linkage_exact():
    from oil.organic.signal_distance import average_linkage

    x = np.array([[-50.0, -60.0]])
    y = np.array([[-54.0, -60.0], [-50.0, -66.0]])
    # Eq. 3.3: the mean of sqrt(16 / 2) and sqrt(36 / 2)
    assert average_linkage(x, y) == pytest.approx((np.sqrt(8.0) + np.sqrt(18.0)) / 2)
    assert average_linkage(x, y[:0]) == np.inf and average_linkage(x[:0], y) == np.inf
    # an AP at the unheard value in both binds is not counted (M = 1 with unheard = -60)
    assert average_linkage(x, y[:1], unheard=-60.0) == pytest.approx(4.0)


def test_threshold_fit_needs_two_distances_of_each_kind():
    assert ThresholdTuner().fit([1.0, 2.0], [3.0, 4.0]).n_same_ == 2
    for same, diff in (([1.0, 2.0], [3.0]), ([1.0], [3.0, 4.0])):
        with pytest.raises(ValueError, match="need at least two distances of each kind"):
            ThresholdTuner().fit(same, diff)
    with pytest.raises(ValueError, match="method must be 'kde' or 'hist'"):
        ThresholdTuner("nope").fit([1.0, 2.0], [3.0, 4.0])
