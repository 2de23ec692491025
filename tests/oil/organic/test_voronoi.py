import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from oil.organic.voronoi import NO_SITE, VoronoiFloor


def _line():
    # five spaces on a line at x = 0, 1, 2, 3, 10
    return VoronoiFloor(np.array([[0, 0], [1, 0], [2, 0], [3, 0], [10, 0]]), list("abcde"))


def test_eq31_hand_example():
    v = _line()
    v.add_site("a")
    assert v.n("a") == 4 and v.r("a") == pytest.approx(10.0)
    v.add_site("d")
    # a's cell: a, b (b is 1 from a, 2 from d); c is 1 from d -> d's cell: c, d, e
    assert v.cell("a").tolist() == [0, 1]
    assert v.n("a") == 1 and v.r("a") == pytest.approx(1.0)
    assert v.n("d") == 2 and v.r("d") == pytest.approx(7.0)
    assert [v.names[i] for i in v.unbound_in_cell("d")] == ["c", "e"]
    v.remove_site("a")
    assert v.n("d") == 4 and v.r("d") == pytest.approx(7.0)  # a is unbound now
    assert v.site_of("a") == 3
    v.remove_site("d")
    assert v.site_of("a") == NO_SITE


def test_tie_goes_to_lowest_index():
    v = VoronoiFloor(np.array([[0, 0], [1, 0], [2, 0]]))
    v.add_site(2)
    v.add_site(0)
    assert v.site_of(1) == 0


def test_to_dict_serialisable():
    import json

    v = _line()
    v.add_site("a")
    d = json.loads(json.dumps(v.to_dict()))
    assert d["sites"]["a"]["n"] == 4 and d["coverage"] == pytest.approx(0.2)


def _check(v: VoronoiFloor) -> None:
    owner, d2 = v.full_recompute()
    np.testing.assert_array_equal(v.owner, owner)
    np.testing.assert_allclose(v.dist2, d2)
    for s, mem in v.members.items():
        assert v.bound[s]
        np.testing.assert_array_equal(np.sort(mem), np.flatnonzero(owner == s))
        assert v.reach2[s] >= (d2[mem].max() if len(mem) else 0.0) - 1e-9


def test_remove_site_reassigns_each_member_to_its_own_nearest_site():
    # 13 spaces at x = 0..12, sites at 0, 5 and 12; 5's cell is x = 3..8. Removing 5: its
    # members split between 0 (x <= 6; 6 is a tie, the lower index wins) and 12 (x >= 7),
    # not all to 0, the remaining site nearest to 5
    v = VoronoiFloor(np.array([[x, 0.0] for x in range(13)]))
    for s in (0, 5, 12):
        v.add_site(s)
    assert v.owner.tolist() == [0] * 3 + [5] * 6 + [12] * 4
    v.remove_site(5)
    assert v.owner.tolist() == [0] * 7 + [12] * 6
    assert v.cell(12).tolist() == list(range(7, 13))
    assert v.r(0) == pytest.approx(6.0) and v.r(12) == pytest.approx(5.0)
    _check(v)


# hard cases kept as explicit examples (CI runs derandomised, tests/conftest.py): a removed
# site whose members belong to several remaining sites, on random points and on a tie grid
@settings(max_examples=60, deadline=None)
@example(n=12, grid=False, seed=3, ops=[(True, 0), (True, 1), (True, 2), (False, 1)])
@example(n=12, grid=True, seed=2, ops=[(True, 0), (True, 1), (True, 2), (False, 1)])
@example(n=13, grid=True, seed=0, ops=[(True, i) for i in range(13)] + [(False, 6), (False, 3)])
@given(
    n=st.integers(2, 40),
    grid=st.booleans(),
    seed=st.integers(0, 10_000),
    ops=st.lists(st.tuples(st.booleans(), st.integers(0, 39)), min_size=1, max_size=60),
)
def test_incremental_equals_full_recompute(n, grid, seed, ops):
    rng = np.random.default_rng(seed)
    # integer grids produce many exact ties; random points do not
    xy = rng.integers(0, 6, (n, 2)).astype(float) if grid else rng.uniform(0, 50, (n, 2))
    v = VoronoiFloor(xy)
    for add, i in ops:
        i %= n
        if add:
            v.add_site(i)
        else:
            v.remove_site(i)
        _check(v)


def test_incremental_work_is_local():
    xy = np.stack(np.meshgrid(np.arange(60.0), np.arange(60.0)), -1).reshape(-1, 2)
    v = VoronoiFloor(xy)
    rng = np.random.default_rng(0)
    for i in rng.choice(len(xy), 300, replace=False):
        v.add_site(int(i))
    v.work = 0
    v.add_site(int(np.flatnonzero(~v.bound)[0]))
    assert v.work < len(xy) / 10


def _abc():
    # a (0, 0), b (1, 0), c (5, 0): b is nearest a
    return np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 0.0]]), ("a", "b", "c")


def test_from_state_adopts_the_stored_cells_without_a_distance_search():
    """A fitting state is taken as stored (O(n), no search): b stays in c's cell although a
    is nearer, which a recompute would change."""
    xy, names = _abc()
    stored = {"bound": ["a", "c"], "site": {"a": "a", "b": "c", "c": "c"}}
    vf = VoronoiFloor.from_state(xy, names, stored)
    assert vf.to_state() == stored
    assert vf.bound.tolist() == [True, False, True]
    assert [vf.site_of(k) for k in range(3)] == [0, 2, 2]
    assert vf.cell("c").tolist() == [1, 2] and vf.cell("a").tolist() == [0]
    assert vf.dist2.tolist() == [0.0, 16.0, 0.0] and vf.r("c") == 4.0
    nothing = {"bound": [], "site": {"a": None, "b": None, "c": None}}
    assert VoronoiFloor.from_state(xy, names, nothing).to_state() == nothing


@pytest.mark.parametrize(
    "site",
    [
        {"a": "a", "b": "x", "c": "c"},  # unknown site
        {"a": "a", "b": "b", "c": "c"},  # b is not bound
        {"a": "a", "b": None, "c": "c"},  # b in no cell while sites exist
        {"a": "a"},  # another plan
    ],
)
def test_from_state_recomputes_a_state_that_does_not_fit(site):
    xy, names = _abc()
    vf = VoronoiFloor.from_state(xy, names, {"bound": ["a", "c"], "site": site})
    assert vf.to_state() == {"bound": ["a", "c"], "site": {"a": "a", "b": "a", "c": "c"}}
    empty = VoronoiFloor.from_state(
        xy, names, {"bound": [], "site": {"a": "a", "b": None, "c": None}}
    )
    assert empty.to_state() == {"bound": [], "site": dict.fromkeys(names)}


def test_unbound_in_cell_nearest_first_ties_by_index():
    # site 0 at (10, 10); unbound 1..8 alternately 1 m and 2 m away
    xy = [(10, 10), (11, 10), (12, 10), (10, 11), (10, 12), (9, 10), (8, 10), (10, 9), (10, 8)]
    v = VoronoiFloor(np.array(xy, dtype=float))
    v.add_site(0)
    assert v.unbound_in_cell(0).tolist() == [1, 3, 5, 7, 2, 4, 6, 8]
    assert v.to_dict()["sites"]["0"]["unbound"] == ["1", "3", "5", "7", "2", "4", "6", "8"]


def test_to_dict_of_a_cell_without_unbound_spaces():
    v = VoronoiFloor(np.array([[0.0, 0.0], [4.0, 0.0]]), ["a", "b"])
    v.add_site("a")
    v.add_site("b")
    d = v.to_dict()
    assert d["sites"]["a"] == {"n": 0, "r": 0.0, "centroid": [0.0, 0.0], "unbound": []}
    assert (d["coverage"], d["n_spaces"], d["version"]) == (1.0, 2, 2)


def test_set_bound_changes_only_the_spaces_that_differ():
    v = _line()
    v.set_bound(["a", "d"])
    assert v.version == 2 and v.bound.tolist() == [True, False, False, True, False]
    v.set_bound(["d", "a"])  # nothing changes: no update
    assert v.version == 2
    v.set_bound(["d", "e"])  # one removal, one addition
    assert v.version == 4 and [v.site_of(k) for k in range(5)] == [3, 3, 3, 3, 4]
