"""Route-network cells and the per-cell fingerprints learned from placed scans."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy import sparse
from scipy.spatial import cKDTree

from oil.fingerprint.cells import (
    CellFingerprints,
    _column_sums,
    fit_cell_fingerprints,
    place_scans,
    positions_at,
    route_cells,
    survey_path,
)
from oil.routes.network import RouteNetwork


def l_network(floor: str = "F1") -> RouteNetwork:
    """(0,0) - (10,0) - (10,10): an L of two 10 m edges, plus a stair edge to ignore."""
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [10.0, 10.0]])
    n = len(xy)
    s = np.array(["a", "a", "a", "st"], dtype=object)
    return RouteNetwork(
        xy=xy,
        floor=np.array([floor, floor, floor, "F2"], dtype=object),
        level=np.array([1, 1, 1, 2]),
        space=s,
        space_type=np.array(["CORR"] * n, dtype=object),
        category=np.array(["corridor"] * n, dtype=object),
        kind=np.array(["interior"] * n, dtype=object),
        portal_class=np.array([""] * n, dtype=object),
        portal_kind=np.array([""] * n, dtype=object),
        door=np.zeros(n, bool),
        other_space=np.array([""] * n, dtype=object),
        edges=np.array([[0, 1], [1, 2], [2, 3]]),
        length=np.array([10.0, 10.0, 5.0]),
        edge_kind=np.array(["horizontal", "horizontal", "stair"], dtype=object),
        role=np.array(["intra", "intra", "vertical"], dtype=object),
        direction=np.array(["", "", "up"], dtype=object),
        floor_diff=np.array([0, 0, 1]),
    )


def test_route_cells_cut_edges_and_link_them():
    cells = route_cells(l_network(), "F1", spacing=2.0)
    assert cells.n == 10  # 5 per edge; the stair edge is not horizontal
    assert np.allclose(cells.xy[:5], [[1, 0], [3, 0], [5, 0], [7, 0], [9, 0]])
    assert np.allclose(cells.xy[5:], [[10, 1], [10, 3], [10, 5], [10, 7], [10, 9]])
    adj = cells.adjacency.toarray()
    assert (adj == adj.T).all() and not adj.diagonal().any()
    assert adj[0, 1] and adj[3, 4] and not adj[0, 2]
    assert adj[4, 5]  # the two end cells meet at node 1
    assert adj.sum() == 2 * 9  # a chain of ten cells
    assert route_cells(l_network(), "F2").n == 0


def test_positions_at_interpolates_waypoints():
    p = positions_at(np.array([-1.0, 0.5, 1.5, 9.0]), np.array([0.0, 1.0, 2.0]),
                     np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]]))  # fmt: skip
    assert np.allclose(p, [[0, 0], [1, 0], [2, 1], [2, 2]])


def _survey():
    """One walk along the L at 1 m/s; AP 'a' strong near the start, 'b' near the end."""
    wt = np.array([0.0, 10.0, 20.0])
    wxy = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    scans = []
    for t in np.arange(0.0, 20.0, 1.0):
        x = positions_at(np.array([t]), wt, wxy)[0]
        da, db = np.hypot(*x), np.hypot(*(x - [10.0, 10.0]))
        scans.append((("a", "b", "rare"), np.array([-40 - 2 * da, -40 - 2 * db, -90.0]), t))
    return scans, wt, wxy


def test_place_scans_and_fit_fingerprints():
    scans, wt, wxy = _survey()
    placed = place_scans([(scans, wt, wxy)], min_readings=5)
    assert placed.ap_ids == ("a", "b", "rare")
    assert placed.x.shape == (20, 3)
    assert np.allclose(placed.xy[3], [3.0, 0.0])
    assert placed.x[0, 0] == pytest.approx(60.0)  # -40 dBm -> 60 above the floor
    cells = route_cells(l_network(), "F1", spacing=2.0)
    fp = fit_cell_fingerprints(cells, placed, bandwidth=1.0, prior_weight=0.0)
    a, b = fp.mu[:, 0], fp.mu[:, 1]
    assert a[0] > a[4] > a[9] and b[9] > b[5] > b[0]
    # cell (5, 0): scans at x = 2..8 weigh symmetrically, and 'a' is linear in x there
    assert a[2] == pytest.approx(60 - 2 * 5.0, abs=1e-4)
    assert (fp.weight > 0).all()


def test_prior_weight_shrinks_unsupported_cells_to_the_floor_mean():
    scans, wt, wxy = _survey()
    placed = place_scans([(scans[:5], wt, wxy)], min_readings=1)  # only the first 4 m
    cells = route_cells(l_network(), "F1", spacing=2.0)
    fp = fit_cell_fingerprints(cells, placed, bandwidth=1.0, prior_weight=0.05)
    mean = np.asarray(placed.x.mean(axis=0)).ravel()
    assert fp.weight[9] == 0.0
    assert np.allclose(fp.mu[9], mean, atol=1e-4)
    assert not np.allclose(fp.mu[0], mean, atol=1.0)


def test_wire_round_trip():
    scans, wt, wxy = _survey()
    cells = route_cells(l_network(), "F1", spacing=2.0)
    fp = fit_cell_fingerprints(cells, place_scans([(scans, wt, wxy)]), version=7)
    back = CellFingerprints.from_wire(fp.to_wire())
    assert back.version == 7 and back.ap_ids == fp.ap_ids and back.floor == "F1"
    assert np.allclose(back.mu, fp.mu, atol=0.05)
    assert np.allclose(back.xy, fp.xy)
    with pytest.raises(ValueError):
        CellFingerprints.from_wire({"kind": "room"})


@settings(max_examples=60, deadline=None)
@given(
    hnp.arrays(
        np.float32,
        st.tuples(st.integers(0, 7), st.integers(0, 5)),
        elements=st.sampled_from([0.0, 0.0, 0.04, 0.05, 12.34, 55.55, 99.9]).map(np.float32),
    ),
    st.sampled_from([0.1, 1.0]),
)
def test_wire_layout_is_scipys_sparse_rows_and_columns(mu, step):
    # form 1 lists mu's non-zeros as scipy's CSR does, form 2 the local means' as its CSC
    n, a = mu.shape
    fp = CellFingerprints(
        "F1",
        tuple(f"ap{j}" for j in range(a)),
        np.zeros((n, 2)),
        mu,
        np.linspace(0.0, 2.0, n),
        2.0,
        prior=np.full(a, 5.0),
        prior_weight=0.5,
    )
    m = sparse.csr_matrix(np.rint(mu * 10).astype(np.int32))
    doc = fp.to_wire()
    assert (doc["indptr"], doc["indices"], doc["mu_dB10"]) == tuple(
        x.tolist() for x in (m.indptr, m.indices, m.data)
    )
    loc = sparse.csc_matrix(np.rint(fp.local_means() / step).astype(np.int32))
    loc.sort_indices()
    c = fp.to_wire(compact=True, step=step)
    assert c["colptr"] == loc.indptr.tolist()
    ptr = loc.indptr
    assert np.array_equal(_column_sums(np.asarray(c["cell_deltas"], np.int64), ptr), loc.indices)
    assert np.array_equal(_column_sums(np.asarray(c["local_deltas"], np.int64), ptr), loc.data)
    for compact, want in ((False, doc), (True, c)):
        arrays = fp.to_wire(compact=compact, step=step, arrays=True)
        assert {
            k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in arrays.items()
        } == want


def test_survey_path_follows_the_steps_through_the_waypoints():
    # a zig-zag of 1 m steps between waypoints 0 and 6 m east: the path leaves the line
    st = np.arange(1.0, 7.0)
    sv = np.array([[0.8, 0.6], [0.8, -0.6]] * 3)
    wt, wxy = np.array([0.0, 3.0, 6.0]), np.array([[0.0, 0.0], [2.4, 0.6], [4.8, 0.0]])
    t, xy = survey_path(wt, wxy, st, sv)
    assert np.allclose(positions_at(wt, t, xy), wxy)  # through every waypoint
    assert np.allclose(positions_at(np.array([1.0, 2.0]), t, xy), [[0.8, 0.6], [1.6, 0.0]])
    scans = [(("a",), np.array([-50.0]), 1.0), (("a",), np.array([-60.0]), 2.0)]
    p = place_scans([(scans, wt, wxy)], min_readings=1, paths=[(t, xy)])
    assert np.allclose(p.xy, [[0.8, 0.6], [1.6, 0.0]])
    q = place_scans([(scans, wt, wxy)], min_readings=1, paths=[None])
    assert np.allclose(q.xy, positions_at(np.array([1.0, 2.0]), wt, wxy))
    # no steps: the straight lines
    t0, xy0 = survey_path(wt, wxy, np.empty(0), np.empty((0, 2)))
    assert np.allclose(xy0, wxy)


def test_adaptive_k_widens_the_kernel_only_where_the_survey_is_sparse():
    scans, wt, wxy = _survey()
    placed = place_scans([(scans[:5], wt, wxy)], min_readings=1)  # only the first 4 m
    cells = route_cells(l_network(), "F1", spacing=2.0)
    fixed = fit_cell_fingerprints(cells, placed, bandwidth=1.0, prior_weight=0.05)
    wide = fit_cell_fingerprints(cells, placed, bandwidth=1.0, prior_weight=0.05, adaptive_k=3)
    mean = np.asarray(placed.x.mean(axis=0)).ravel()
    assert fixed.weight[9] == 0.0 and wide.weight[9] > 0.05  # the far cell: nearest scans
    # the far cell: a Gaussian of its 3rd-nearest scan's distance over the (five) scans
    d = np.hypot(*(placed.xy - cells.xy[9]).T)
    w = np.exp(-0.5 * (d / np.sort(d)[2]) ** 2)
    x = placed.x.toarray()
    assert np.allclose(wide.mu[9], (w @ x + 0.05 * mean) / (w.sum() + 0.05), atol=1e-3)
    d3, _ = cKDTree(placed.xy).query(cells.xy, k=[3])  # the 3rd scan within the bandwidth:
    same = d3[:, 0] <= 1.0  # the fixed kernel's fingerprint, unchanged
    assert same.any() and np.allclose(wide.mu[same], fixed.mu[same])


@st.composite
def _timed_survey(draw, spread: bool):
    """A random walk along x (0..12 m in 12 s): scans of random APs, each reading heard up
    to 4 s before its scan's time (``spread``) or exactly at it."""
    n = draw(st.integers(1, 12))
    aps = ["a", "b", "c", "d"]
    scans = []
    for _ in range(n):
        t = draw(st.floats(0.0, 12.0))
        heard = draw(st.lists(st.sampled_from(aps), min_size=1, max_size=4, unique=True))
        rssi = np.array(draw(st.lists(st.floats(-99.0, -30.0), min_size=len(heard),
                                      max_size=len(heard))))  # fmt: skip
        lag = np.array(draw(st.lists(st.floats(0.0, 4.0), min_size=len(heard),
                                     max_size=len(heard))))  # fmt: skip
        scans.append((tuple(heard), rssi, t, t - lag if spread else np.full(len(heard), t)))
    return scans


_WAY_T, _WAY_XY = np.array([0.0, 12.0]), np.array([[0.0, 0.0], [12.0, 0.0]])


def _line_cells():
    return route_cells(_line_network(), "F1", spacing=1.0)


def _line_network() -> RouteNetwork:
    """A 14 m corridor along x from -1 m (one edge)."""
    net = l_network()
    xy = net.xy.copy()
    xy[0], xy[1] = [-1.0, 0.0], [13.0, 0.0]
    return replace(net, xy=xy, length=np.array([14.0, 10.0, 5.0]))


@settings(max_examples=40, deadline=None)
@given(_timed_survey(spread=False), st.sampled_from([0.0, 0.05]), st.floats(0.5, 3.0))
def test_readings_at_their_scans_time_fit_bit_for_bit_as_today(scans, m, bw):
    cells = _line_cells()
    today = place_scans([([s[:3] for s in scans], _WAY_T, _WAY_XY)], min_readings=1)
    timed = place_scans([(scans, _WAY_T, _WAY_XY)], min_readings=1)
    assert today.reading_xy is None and timed.reading_xy is not None
    assert np.array_equal(timed.reading_xy, np.repeat(timed.xy, np.diff(timed.x.indptr), 0))
    a = fit_cell_fingerprints(cells, today, bandwidth=bw, prior_weight=m)
    b = fit_cell_fingerprints(cells, timed, bandwidth=bw, prior_weight=m)
    assert np.array_equal(a.mu, b.mu) and np.array_equal(a.weight, b.weight)


def _dense_fit(cells, placed, bw, m):
    """The reading-time fingerprint by its definition, densely: a heard entry weighs the
    kernel at its reading's position, a "not heard" zero the kernel at its scan's."""

    def k(p):
        d = np.linalg.norm(cells.xy[:, None, :] - p[None, :, :], axis=2)
        return np.where(d <= 3 * bw, np.exp(-0.5 * (d / bw) ** 2), 0.0)

    x = placed.x.toarray().astype(float)
    heard = np.zeros(x.shape, bool)
    heard[np.repeat(np.arange(x.shape[0]), np.diff(placed.x.indptr)), placed.x.indices] = True
    w = k(placed.xy)  # (N, S)
    pos = np.zeros(x.shape + (2,))
    pos[heard] = placed.reading_xy  # row-major, as x.data
    mean = x.mean(axis=0)
    mu = np.empty((cells.n, x.shape[1]))
    for a in range(x.shape[1]):
        wa = np.where(heard[:, a][None, :], k(pos[:, a]), w)
        wa = np.where(w.sum(axis=1, keepdims=True) > 0, wa, 0.0)  # unreached: the prior
        mu[:, a] = (wa @ x[:, a] + m * mean[a]) / (wa.sum(axis=1) + m)
    return mu


@settings(max_examples=40, deadline=None)
@given(_timed_survey(spread=True), st.floats(1.0, 3.0))
def test_readings_at_their_own_time_fit_the_definition(scans, bw):
    cells = _line_cells()
    placed = place_scans([(scans, _WAY_T, _WAY_XY)], min_readings=1)
    fp = fit_cell_fingerprints(cells, placed, bandwidth=bw, prior_weight=0.05)
    assert np.allclose(fp.mu, _dense_fit(cells, placed, bw, 0.05), atol=1e-3)
    x = placed.x.toarray()
    top = np.maximum(x.max(axis=0), x.mean(axis=0))  # a weighted mean of readings and prior
    assert (fp.mu >= -1e-4).all() and (fp.mu <= top[None, :] + 1e-3).all()
    # the compact form still carries mu (a barely reached cell's local mean is far from
    # its mu, so the weight's rounding to 1e-4 costs more there: within 0.06 dB from 0.1)
    back = CellFingerprints.from_wire(fp.to_wire(compact=True))
    ok = fp.weight >= 0.1
    assert np.allclose(back.mu[ok], fp.mu[ok], atol=0.06)
    assert np.allclose(back.mu, fp.mu, atol=1.0)


def test_readings_heard_before_the_scan_are_placed_back_where_they_were():
    """AP 'a' peaks at x = 4 m but the phone reports it 3 s late (with 'b', heard on
    time): with the scan at its median heard time 'a' is smeared 1.5 m on; placed at its
    own time it peaks where it is."""
    scans = []
    for t in np.arange(0.0, 12.0, 0.5):
        ra = -40.0 - 4.0 * abs((t - 3.0) - 4.0)  # heard at t - 3 (walking 1 m/s along x)
        scans.append((("a", "b"), np.array([ra, -60.0]), t - 1.5, np.array([t - 3.0, t])))
    cells = _line_cells()
    peak = {}
    for timed in (False, True):
        sc = scans if timed else [s[:3] for s in scans]
        fp = fit_cell_fingerprints(cells, place_scans([(sc, _WAY_T, _WAY_XY)], min_readings=1),
                                   bandwidth=1.0, prior_weight=0.05)  # fmt: skip
        peak[timed] = float(cells.xy[np.argmax(fp.mu[:, 0]), 0])
    assert abs(peak[True] - 4.0) <= 0.5 and abs(peak[False] - 5.5) <= 0.5


def test_reading_times_need_every_scan_and_no_adaptive_kernel():
    scans = [(("a",), np.array([-50.0]), 2.0, np.array([1.0])), (("a",), np.array([-60.0]), 4.0)]
    assert place_scans([(scans, _WAY_T, _WAY_XY)], min_readings=1).reading_xy is None
    dup = [(("a", "a", "z"), np.array([-50.0, -50.0, -70.0]), 2.0, np.array([1.0, 3.0, 0.0]))]
    p = place_scans([(dup, _WAY_T, _WAY_XY)], min_readings=2)  # "a" twice: its mean position
    assert p.ap_ids == ("a",) and p.reading_xy.tolist() == [[2.0, 0.0]]
    with pytest.raises(ValueError, match="adaptive_k"):
        fit_cell_fingerprints(_line_cells(), p, adaptive_k=3)
