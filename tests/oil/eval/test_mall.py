"""The mall evaluation on real traces: one floor, a few walks (the full run is the CLI's)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from oil.datasets import ilc_site
from oil.eval.mall import MallConfig, evaluate_mall
from oil.eval.mall_data import iter_mall_traces, read_mall_trace
from oil.floorplan.mall import load_mall_floor
from oil.routes.build import build_route_network

site = ilc_site("site1")
# skips without the traces, fails under CI=true (tests/conftest.py)
needs_data = pytest.mark.data(
    site / "F4" / "traces", site / "F4" / "geojson_map.json", site / "F4" / "floor_info.json"
)


@pytest.fixture(scope="module")
def f4():
    info = json.loads((site / "F4" / "floor_info.json").read_text())["map_info"]
    res = load_mall_floor(
        (site / "F4" / "geojson_map.json").read_bytes(),
        floor_name="F4",
        level=4,
        width=info["width"],
        height=info["height"],
    )
    return res.building, build_route_network(res.building)


@needs_data
def test_read_mall_trace_streams():
    f = sorted((site / "F4" / "traces").glob("*.txt.gz"))[0]
    tr = read_mall_trace(f)
    assert tr.floor == "F4"
    assert len(tr.acc_t) > 500 and tr.acc.shape == (len(tr.acc_t), 3)
    assert np.allclose(np.linalg.norm(tr.rot, axis=1), 1.0)
    assert len(tr.way_t) >= 2 and np.all(np.diff(tr.way_t) > 0)
    scans = tr.fresh_scans(max_age=5.0)
    assert scans and all(np.all(s.t - s.heard <= 5.0) for s in scans)
    t, b, r = tr.unique_readings()
    assert len(t) < len(tr.wifi_t)  # cached readings repeat across scans
    assert len(set(zip(b.tolist(), t.round(3).tolist(), strict=True))) == len(t)


@needs_data
def test_mall_protocol_one_floor(f4):
    building, net = f4
    traces = list(iter_mall_traces(site, "F4", limit=12))
    assert len(traces) == 12
    errors: dict = {}
    cfg = MallConfig(folds=3, spacing=2.0)  # 8 training walks a fold: coarse fingerprints
    r = evaluate_mall(site, building, net, floors=["F4"], limit=12, cfg=cfg, errors_out=errors)
    assert r["n_traces"] == 12 and r["n_waypoints"] == len(errors["fused"]) == 114
    assert r["floor_hit_trace"] == 1.0  # one floor
    # measured with F4's folds as a run over every floor draws them: mean 5.83, median
    # 2.82, online mean 6.61, WiFi-only mean 20.86 m (a test walk far from the 8 training
    # walks); with F4's folds drawn first, as before: 6.07 / 3.10 / 7.06 / 7.75 m
    assert r["mean_error_m"] < 6.8
    assert r["median_error_m"] < 3.7
    assert r["online_mean_error_m"] < 8.0
    assert r["mean_error_m"] < r["wifi_only"]["mean_error_m"]  # fusion beats WiFi alone
    s = r["pdr_fits"][0]
    assert 0.55 < s["stride_m"] < 0.75 and abs(s["heading_offset_rad"]) < 0.2


def _estimate():
    from oil.eval.mall import TrackEstimate

    t = np.array([1.0, 2.0, 3.0, 4.0])
    xy = np.column_stack([t, np.zeros(4)])  # 1 m/s east
    steps_t = np.array([0.5, 1.5, 2.5, 3.5])
    return TrackEstimate(
        floor="F1",
        t=t,
        smoothed=xy,
        online=xy + [0.0, 1.0],
        wifi_t=np.array([2.0]),
        wifi_xy=np.array([[2.0, 0.0]]),
        states=np.zeros(4, int),
        pdr_t=steps_t,
        pdr_cum=np.column_stack([np.arange(1.0, 5.0), np.zeros(4)]),
        mass=np.array([0.5, 0.6, 0.7, 0.8]),
        first_fix=1,
    )


def test_online_is_causal_and_starts_at_the_first_fix():
    est = _estimate()
    # at 3.2 s: the filtered state of 3 s, moved by the steps after it (none until 3.5 s)
    # at 3.6 s: plus the step at 3.5 s; before the first fix (state 1, 2 s): moved back
    got = est.online_at(np.array([3.2, 3.6, 0.0, 2.0]))
    assert np.allclose(got, [[3.0, 1.0], [4.0, 1.0], [0.0, 1.0], [2.0, 1.0]])


def test_trajectory_rows_and_geojson():
    from types import SimpleNamespace

    from oil.eval.mall_run import trajectory_geojson, trajectory_rows

    est = _estimate()
    cells = SimpleNamespace(
        xy=np.array([[1.0, 0.0], [4.0, 0.0]]), space=np.array(["F1/a", "F1/b"], dtype=object)
    )
    rows = trajectory_rows(est, SimpleNamespace(cells=cells), hz=3.0)
    assert len(rows) == 10  # 1 s .. 4 s at 3 Hz
    assert rows[0] == {"t": 1.0, "x": 1.0, "y": 0.0, "floor": "F1", "space": "F1/a",
                       "probability": 0.5}  # fmt: skip
    assert rows[-1]["space"] == "F1/b" and rows[-1]["probability"] == 0.8
    gj = trajectory_geojson(est, rows, {"fused": np.array([1.0, 2.0])})
    kinds = [f["properties"]["feature_type"] for f in gj["features"]]
    assert kinds[:2] == ["smoothed", "online"] and kinds.count("estimate") == 10
    assert gj["features"][0]["geometry"]["coordinates"][-1] == [4.0, 0.0]
    assert gj["properties"]["waypoint_errors_m"] == {"fused": [1.0, 2.0]}


def test_check_folds():
    from oil.eval.mall import _check_folds

    assert _check_folds(None, 5) == [0, 1, 2, 3, 4]
    assert _check_folds([3, 1, 1], 5) == [1, 3]
    for bad in ([], [5], [-1]):
        with pytest.raises(ValueError):
            _check_folds(bad, 5)


@pytest.mark.parametrize("loaded", [["F2"], ["F3", "B1"], ["F3"]])
def test_a_floor_has_the_full_runs_folds_whatever_else_is_loaded(tmp_path, loaded):
    from oil.eval.mall import _fold_assignment

    sizes = {"B1": 7, "F1": 5, "F2": 9, "F3": 6}
    for f, n in sizes.items():
        (tmp_path / f / "traces").mkdir(parents=True)
        for i in range(n):
            (tmp_path / f / "traces" / f"w{i}.txt").write_text("")
    cfg = MallConfig(folds=3)
    full = _fold_assignment(tmp_path, {f: [None] * n for f, n in sizes.items()}, cfg, None)
    rng = np.random.default_rng(cfg.seed)  # the full run's folds are the draws as before
    for f, n in sizes.items():
        np.testing.assert_array_equal(full[f], rng.permutation(n) % cfg.folds)
    part = _fold_assignment(tmp_path, {f: [None] * sizes[f] for f in loaded}, cfg, None)
    assert list(part) == sorted(loaded)
    for f in loaded:
        np.testing.assert_array_equal(part[f], full[f])
    # the draws used to follow the loaded floors only: F3 alone would take B1's draw
    alone = np.random.default_rng(cfg.seed).permutation(sizes["F3"]) % cfg.folds
    assert not np.array_equal(full["F3"], alone)
    # a limit caps the draws of the floors left out as it caps the loaded ones
    capped = _fold_assignment(tmp_path, {f: [None] * min(n, 4) for f, n in sizes.items()},
                              cfg, 4)  # fmt: skip
    one = _fold_assignment(tmp_path, {"F3": [None] * 4}, cfg, 4)
    np.testing.assert_array_equal(one["F3"], capped["F3"])


def _corridor_walks(n_walks: int = 4):
    """Cells along a 10 m corridor, two APs fading in opposite directions, walks along it."""
    from scipy import sparse

    from oil.eval.mall import TraceInput
    from oil.eval.mall_data import MallTrace
    from oil.fingerprint.cells import RouteCells
    from oil.motion.pdr import StepTrack

    n = 11
    xy = np.column_stack([np.arange(n, dtype=float), np.zeros(n)])
    adj = sparse.diags([np.ones(n - 1), np.ones(n - 1)], [1, -1], shape=(n, n), format="csr")
    cells = RouteCells("F1", xy, np.zeros(n, int), xy[:, 0] / 10, np.full(n, "F1/c", object),
                       adj.astype(bool), 1.0)  # fmt: skip
    rng = np.random.default_rng(0)
    pairs = []
    for w in range(n_walks):
        t = np.arange(0.5, 10.0, 1.0)  # 1 m/s from x = 0 to 10
        scans = [(("a", "b"), np.array([-30 - 5 * x, -80 + 5 * x]) + rng.normal(0, 2, 2), x)
                 for x in t]  # fmt: skip
        e = np.empty(0)
        tr = MallTrace(f"w{w}", "F1", e, np.empty((0, 3)), e, np.empty((0, 3)), e,
                       np.empty((0, 4)), e, np.empty(0, object), e, e,
                       np.array([0.0, 10.0]), np.array([[0.0, 0.0], [10.0, 0.0]]))  # fmt: skip
        pairs.append((TraceInput(tr.name, 10.0, StepTrack(e, e), scans), tr))
    return cells, pairs


def test_wifi_scale_sharpens_the_fused_wifi_only():
    from oil.eval.mall import fit_floor

    cells, pairs = _corridor_walks()
    cfg = MallConfig(min_readings=1)
    m1 = fit_floor(cells, pairs, cfg)
    m2 = fit_floor(cells, pairs, replace(cfg, wifi_scale=2.0))
    assert m2.wifi.beta == pytest.approx(2.0 * m1.wifi.beta)
    assert m2.wifi.eps == m1.wifi.eps and m2.wifi.point_beta == m1.wifi.point_beta
    # the WiFi of the corridor places a scan heard at x = 7 near x = 7
    scan = [(("a", "b"), np.array([-65.0, -45.0]))]
    assert abs(m1.wifi.positions(m1.wifi.sq_distance(m1.wifi.batch(scan)))[0, 0] - 7.0) < 1.5


def test_wifi_support_is_fitted_on_the_held_out_half_and_tempered():
    from oil.eval.mall import fit_floor

    cells, pairs = _corridor_walks()
    cfg = MallConfig(min_readings=1)
    assert cfg.wifi_support  # the default
    plain = fit_floor(cells, pairs, replace(cfg, wifi_support=False)).wifi
    m1 = fit_floor(cells, pairs, cfg).wifi
    m2 = fit_floor(cells, pairs, replace(cfg, wifi_scale=2.0)).wifi
    assert (plain.kappa, plain.alpha) == (0.0, 0.0) and plain.beta == pytest.approx(10**-1.25)
    # the corridor's sparse ends: the widest support variance of the grid
    assert (m1.kappa, m1.alpha, m1.eps) == (0.25, 20.0, 1e-6)
    assert m1.beta == pytest.approx(10**-1.25)
    # wifi_scale tempers the whole log-likelihood: beta and alpha alike
    assert (m2.kappa, m2.alpha) == (0.25, 40.0) and m2.beta == pytest.approx(2 * 10**-1.25)


def test_wifi_support_joint_eps_reaches_the_fit(monkeypatch):
    from oil.eval.mall import fit_floor
    from oil.matching.wifi import CellWiFiModel

    seen, fit_beta = [], CellWiFiModel.fit_beta

    def spy(self, *a, **k):  # type: ignore[no-untyped-def]
        seen.append(k.get("joint_eps"))
        return fit_beta(self, *a, **k)

    monkeypatch.setattr(CellWiFiModel, "fit_beta", spy)
    cells, pairs = _corridor_walks()
    cfg = MallConfig(min_readings=1)
    assert not cfg.wifi_support_joint_eps  # the default: eps of the plain fit
    m0 = fit_floor(cells, pairs, cfg).wifi
    m1 = fit_floor(cells, pairs, replace(cfg, wifi_support_joint_eps=True)).wifi
    assert seen == [False, True]
    assert m1.eps == m0.eps == 1e-6  # the clean corridor: the smallest floor either way


def test_wifi_mixture_is_fitted_on_the_held_out_half_and_decodes():
    from oil.eval.mall import fit_floor, track

    cells, pairs = _corridor_walks(6)
    cfg = MallConfig(min_readings=1, wifi_mixture=True, wifi_mixture_headings=(0.0, 2.0))
    m = fit_floor(cells, pairs, cfg)
    kernel_mean = fit_floor(cells, pairs, replace(cfg, wifi_mixture=False))
    assert m.wifi.mixture is not None and m.wifi.mixture.n_scans == 6 * 10
    # the walks have no steps: no heading, so the heading weight cannot help
    assert np.isnan(m.wifi.mixture.heading).all() and m.wifi.heading_kappa == 0.0
    assert (m.wifi.beta, m.wifi.eps) == pytest.approx((1e-1, 1e-6))  # clean: the sharpest
    assert (m.wifi.kappa, m.wifi.alpha) == (0.0, 0.0)
    # floor scores and the WiFi-only positions stay on the kernel means
    assert m.wifi.point_beta == kernel_mean.wifi.point_beta
    # the mixture is no sharper in space than its position kernel: with the default 1.5 m
    # the no-step walk is pulled to the middle, with 0.5 m it follows the corridor
    est = track(m, pairs[0][0], cfg)
    assert est.smoothed[[0, 4, 9], 0].round(2).tolist() == [2.94, 5.0, 7.26]
    narrow = replace(cfg, wifi_mixture_bandwidth=0.5)
    est = track(fit_floor(cells, pairs, narrow), pairs[0][0], narrow)
    assert est.smoothed[[0, 4, 9], 0].round(2).tolist() == [1.33, 5.0, 9.01]
    # the magnetic weight's fit decodes its held-out walks with the mixture too
    mag = fit_floor(cells, pairs, replace(cfg, magnetic=True, mag_weight_fit=True))
    assert mag.mag_weight == 0.0  # no magnetometer in these walks: every weight ties


def test_wifi_blend_is_fitted_per_floor_on_the_held_out_half():
    from oil.eval.mall import fit_floor, track

    cells, pairs = _corridor_walks(6)
    cfg = MallConfig(min_readings=1, wifi_blend=True)
    assert not MallConfig().wifi_blend  # off by default
    m = fit_floor(cells, pairs, cfg).wifi
    kernel = fit_floor(cells, pairs, MallConfig(min_readings=1)).wifi
    # the kernel-mean part as the default fits it; the mixture's weight and scale of the grids
    assert (m.beta, m.kappa, m.alpha) == (kernel.beta, kernel.kappa, kernel.alpha)
    assert (m.blend, m.blend_scale, m.mixture_beta) == (0.25, 1.41, pytest.approx(0.1))
    assert m.mixture is not None and m.mixture.n_scans == 60
    assert m.point_beta == kernel.point_beta  # the WiFi-only positions: the kernel means
    est = track(fit_floor(cells, pairs, cfg), pairs[0][0], cfg)
    assert est.smoothed[[0, 4, 9], 0].round(2).tolist() == [0.98, 5.0, 9.49]
    # no weight but 0 to choose from: the kernel-mean emission exactly, no mixture kept
    none = fit_floor(cells, pairs, replace(cfg, wifi_blend_weights=())).wifi
    assert none.mixture is None and none.blend == 0.0 and none.eps == kernel.eps
    # wifi_scale tempers the mixture's beta too
    two = fit_floor(cells, pairs, replace(cfg, wifi_scale=2.0)).wifi
    assert two.mixture_beta == pytest.approx(2 * m.mixture_beta) and two.blend == m.blend
    # the magnetic weight's fit decodes its held-out walks with the blend
    mag = fit_floor(cells, pairs, replace(cfg, magnetic=True, mag_weight_fit=True))
    assert mag.mag_weight == 0.0 and mag.wifi.blend == m.blend
    with pytest.raises(ValueError, match="wifi_blend"):  # the mixture alone, or blended
        fit_floor(cells, pairs, replace(cfg, wifi_mixture=True))


def test_wifi_blend_control_rescales_the_kernel_mean_emission(monkeypatch):
    from oil.eval.mall import fit_floor
    from oil.matching.wifi import CellWiFiModel

    cells, pairs = _corridor_walks(6)
    kernel = fit_floor(cells, pairs, MallConfig(min_readings=1)).wifi
    # where w = 0 wins with another scale and eps (a 0 among the weights: the control),
    # the kernel-mean emission takes them, beta and alpha alike, and no mixture
    monkeypatch.setattr(CellWiFiModel, "fit_blend", lambda self, *a, **k: (0.0, 2.0, 1e-3))
    cfg = MallConfig(min_readings=1, wifi_blend=True, wifi_blend_weights=(0.0,))
    m = fit_floor(cells, pairs, cfg).wifi
    assert m.mixture is None and m.blend == 0.0 and m.eps == 1e-3
    assert (m.beta, m.alpha) == pytest.approx((2 * kernel.beta, 2 * kernel.alpha))
    assert m.kappa == kernel.kappa


@needs_data
def test_mall_protocol_some_folds(f4):
    building, net = f4
    cfg = MallConfig(folds=3, spacing=2.0)
    r = evaluate_mall(site, building, net, floors=["F4"], limit=12, cfg=cfg, run_folds=[1])
    assert r["folds_tested"] == [1] and r["n_traces"] == 4  # a third of 12 walks
    assert len(r["pdr_fits"]) == 1 and 0 < r["n_waypoints"] < 114


def test_dedup_enters_each_reading_once():
    from oil.eval.mall import trace_input
    from oil.eval.mall_data import MallTrace

    e, at = np.empty(0), np.arange(200) / 50.0
    acc = np.c_[np.zeros(200), np.zeros(200), np.full(200, 9.81)]
    # scan at 1 s hears a, b; the scan at 3 s repeats b's reading (cached) and hears a anew
    tr = MallTrace(
        "w", "F1", at, acc, e, np.empty((0, 3)), e, np.empty((0, 4)),
        np.array([1.0, 1.0, 3.0, 3.0]), np.array(["a", "b", "a", "b"], dtype=object),
        np.array([-50.0, -70.0, -55.0, -70.0]), np.array([0.8, 0.9, 2.6, 0.9]),
        e, np.empty((0, 2)),
    )  # fmt: skip
    ti = trace_input(tr, MallConfig())
    assert [m.tolist() for m in ti.new] == [[True, True], [True, False]]
    scans, ex = ti.phone_scans(dedup=False)
    assert ex is None and [s[2] for s in scans] == pytest.approx([0.85, 1.75])
    scans, ex = ti.phone_scans(dedup=True)
    assert [s[2] for s in scans] == pytest.approx([0.85, 2.6])  # the new readings' time
    assert [m.tolist() for m in ex] == [[False, False], [False, True]]
    # a scan with nothing new is not entered at all
    tr2 = replace(tr, wifi_seen=np.array([0.8, 0.9, 0.8, 0.9]))
    assert len(trace_input(tr2, MallConfig()).phone_scans(dedup=True)[0]) == 1


def test_ends_pdr_moves_the_end_states_by_the_steps_beyond():
    est = _estimate()  # states at 1..4 s, a 1 m step east at 0.5, 1.5, 2.5, 3.5 s
    t = np.array([0.0, 2.5, 5.0])
    held = est.smoothed_at(t)
    assert np.allclose(held, [[1.0, 0.0], [2.5, 0.0], [4.0, 0.0]])
    moved = replace(est, ends_pdr=True).smoothed_at(t)  # the step at 0.5 s taken back
    assert np.allclose(moved, [[0.0, 0.0], [2.5, 0.0], [4.0, 0.0]])  # none after 4 s


def test_spatial_median_is_the_least_expected_distance():
    from oil.eval.mall import point_estimates, spatial_median

    rng = np.random.default_rng(1)
    xy = rng.uniform(0, 20, (60, 2))
    post = rng.dirichlet(np.full(60, 0.3), size=3)
    med = spatial_median(post, xy, min_dist=1e-6, iters=200)

    def cost(p: np.ndarray) -> np.ndarray:
        return (post * np.linalg.norm(xy[None] - p[:, None], axis=2)).sum(axis=1)

    for d in ([0.3, 0.0], [0.0, -0.3], [0.2, 0.2]):  # no nearby point does better
        assert np.all(cost(med) <= cost(med + d) + 1e-9)
    assert np.all(cost(med) < cost(post @ xy))
    got, mass = point_estimates(post, xy, radius=6.0, how="median")
    assert got.shape == (3, 2) and np.all((mass > 0) & (mass <= 1 + 1e-9))
    with pytest.raises(ValueError, match="how"):
        point_estimates(post, xy, radius=6.0, how="mode")


def _with_field(pair, offset: float = 0.0):  # type: ignore[no-untyped-def]
    """A corridor walk (1 m/s east over 10 s) with a magnetometer: |B| = 45 + 8 sin(x / 3)
    µT at x (plus ``offset``), sampled at 50 Hz; vertical and horizontal constant."""
    ti, tr = pair
    t = np.arange(0.0, 10.0, 0.02)
    norm = 45.0 + 8.0 * np.sin(t / 3.0) + offset
    mag_f = np.c_[norm, np.full_like(t, -30.0), np.full_like(t, 25.0)]
    return replace(ti, mag_t=t, mag_f=mag_f), tr


def test_magnetic_fingerprints_and_emission_on_a_corridor():
    from oil.eval.mall import _mag_offsets, fit_floor, magnetic_emission, walk_posteriors

    cells, pairs = _corridor_walks()
    cfg = MallConfig(min_readings=1, magnetic=True, mag_features=("norm",))
    train = [_with_field(p) for p in pairs]
    model = fit_floor(cells, train, cfg)
    fp = model.magnetic
    assert fp is not None and fp.features == ("norm", "vertical", "horizontal")
    x = cells.xy[:, 0]
    # the kernel mean follows the field (1 s bins at their centres); the 1.5 m kernel and
    # the floor-mean prior flatten the sine a little: 1.10 µT off at its peak (x = 4.7 m)
    assert np.abs(fp.mu[:, 0] - (45.0 + 8.0 * np.sin(x / 3.0)))[2:-2].max() < 1.2
    assert np.allclose(fp.mu[:, 1], -30.0) and fp.spread[:, 1].max() < 1e-6
    assert fp.weight.min() > 2.0  # four walks, each cell within the kernel of some bins
    # a test walk's bins score the cells it is in best (within half a cell of the truth:
    # a bin's mean is the field at its centre, the state is at its end)
    ti, _ = _with_field(pairs[0])
    edges = np.arange(11.0)
    le = magnetic_emission(fp, ti, edges, cfg)
    truth = np.clip(np.rint(edges[1:] - 0.5).astype(int), 0, 10)
    assert np.all(le[np.arange(10), truth] > -1.0)
    assert le.min() < -5.0  # and other cells worse
    # a walk whose phone reads 5 µT high: one EM step recovers most of the offset
    off = _with_field(pairs[0], offset=5.0)[0]
    wp_cfg = replace(cfg, mag_offset="em")
    trans = [model.motion.transitions(d) for d in np.zeros((9, 2))]
    wifi = np.full((10, cells.n), -5.0)  # a WiFi sure of the true cells
    wifi[np.arange(10), truth] = 0.0
    off_s, off_o = _mag_offsets(fp, off, edges, wp_cfg, trans, wifi)
    # 10 bins, shrink 1 + 1 / 9: at most 5 * 10 / 11.1 = 4.5 (measured 3.68: the first
    # pass, with the offset in it, leans to cells that explain part of it)
    assert 3.0 < off_s[0] < 4.6
    assert off_o.shape == (10, 1) and 2.5 < off_o[-1, 0] < 4.6
    assert abs(off_o[0, 0]) < abs(off_o[-1, 0])  # causal: little known after one bin
    wp = walk_posteriors(model, off, wp_cfg)
    assert wp.post.shape == (10, cells.n)
    with pytest.raises(ValueError, match="mag_offset"):
        magnetic_emission(fp, ti, edges, replace(cfg, mag_offset="bogus"))


def _corridor_floor(length: int = 40):
    """A straight corridor of 1 m cells, four APs along it (RSSI falls 1.5 dB a metre)."""
    from scipy import sparse

    from oil.fingerprint.cells import RouteCells

    xy = np.c_[np.arange(length + 1.0), np.zeros(length + 1)]
    i = np.r_[0:length, 1 : length + 1]
    adj = sparse.csr_matrix(
        (np.ones(2 * length, bool), (i, np.r_[1 : length + 1, 0:length])),
        shape=(length + 1, length + 1),
    )
    n = length + 1
    return RouteCells("F1", xy, np.zeros(n, int), xy[:, 0] / length, np.full(n, "c"), adj, 1.0)


def _corridor_walk(name, speed, rng, *, wifi_noise=0.0, scan_dt=1.0, steps=True, field=None,
                   length=40):  # fmt: skip
    """A walk east along :func:`_corridor_floor` at ``speed`` m/s: a step a second (the
    PDR's stride is 1 m), scans every ``scan_dt`` s, waypoints every 4 s, and optionally
    a magnetometer (|B| = ``field(x)``, 10 Hz)."""
    from oil.eval.mall import TraceInput
    from oil.eval.mall_data import MallTrace
    from oil.motion.pdr import StepTrack

    aps, ap_x = ("a", "b", "c", "d"), np.array([0.0, 13.0, 27.0, 40.0])
    dur = length / speed
    e, z3, z4, zs = np.empty(0), np.empty((0, 3)), np.empty((0, 4)), np.empty(0, object)
    scans = [
        (aps, -30 - 1.5 * np.abs(speed * t - ap_x) + wifi_noise * rng.standard_normal(4), t)
        for t in np.arange(0.5, dur, scan_dt)
    ]
    way_t = np.arange(0.0, dur + 1e-9, 4.0)
    tr = MallTrace(name, "F1", e, z3, e, z3, e, z4, e, zs, e, e, way_t,
                   np.c_[speed * way_t, np.zeros(len(way_t))])  # fmt: skip
    st = np.arange(0.5, dur, 1.0)
    steps_ = StepTrack(st, np.zeros(len(st))) if steps else StepTrack(e, e)
    mag_t = mag_f = None
    if field is not None:
        mag_t = np.arange(0.0, dur, 0.1)
        norm = field(speed * mag_t, rng)
        mag_f = np.c_[norm, norm, np.zeros(len(norm))]
    return TraceInput(name, float(dur), steps_, scans, mag_t=mag_t, mag_f=mag_f), tr


def test_path_gain_is_the_transitions_least_squares_within_bounds():
    from oil.eval.mall import path_gain, scaled_displacement

    rng = np.random.default_rng(1)
    d = rng.normal(size=(50, 2))
    g = 0.93 * np.exp(-0.08j)
    xy = np.cumsum(scaled_displacement(d, g), axis=0) + 0.01 * rng.normal(size=(50, 2))
    got = path_gain(xy, d, np.ones(50))
    assert abs(got - g) < 0.01
    far = np.cumsum(scaled_displacement(d, 1.5 * np.exp(-0.5j)), axis=0)
    got = path_gain(far, d, np.ones(50), (0.8, 1.2), 0.1)
    assert np.isclose(abs(got), 1.2) and np.isclose(np.angle(got), -0.1)
    assert path_gain(xy, np.zeros((50, 2)), np.ones(50)) == 1.0  # no steps: unchanged


def test_walk_pdr_recovers_a_walks_longer_strides():
    """The test walk covers 1.12 m a step where the building's stride is 1 m: the EM
    variants estimate the gain from the decoded path, the bank picks its 1.1."""
    from oil.eval.mall import fit_floor, track, walk_posteriors
    from oil.motion.pdr import PDRParams

    rng = np.random.default_rng(0)
    cells = _corridor_floor()
    cfg = MallConfig(min_readings=1, pdr=PDRParams(stride=1.0))
    model = fit_floor(cells, [_corridor_walk(f"w{k}", 1.0, rng, steps=False) for k in range(4)],
                      cfg)  # fmt: skip
    ti, tr = _corridor_walk("t", 1.12, rng, wifi_noise=4.0, scan_dt=3.0)
    got = {}
    for v in ("none", "em", "soft_em", "bank"):
        c = replace(cfg, walk_pdr=v)
        got[v] = (walk_posteriors(model, ti, c).gain, track(model, ti, c))
    assert got["none"][0] == 1.0
    assert 1.05 < abs(got["em"][0]) <= 1.15 and abs(got["soft_em"][0] - 1.12) < 0.03
    assert got["bank"][0] == pytest.approx(1.1)
    # the EM variants leave the online estimate as it was (it cannot see the future)
    assert np.array_equal(got["em"][1].online, got["none"][1].online)
    with pytest.raises(ValueError, match="walk_pdr"):
        walk_posteriors(model, ti, replace(cfg, walk_pdr="oracle"))


def test_bank_online_is_causal():
    """The bank's filtered posterior at a time does not depend on later scans or steps."""
    from oil.eval.mall import TraceInput, fit_floor, walk_posteriors
    from oil.motion.pdr import PDRParams, StepTrack

    rng = np.random.default_rng(2)
    cells = _corridor_floor()
    cfg = MallConfig(min_readings=1, pdr=PDRParams(stride=1.0), walk_pdr="bank")
    model = fit_floor(cells, [_corridor_walk(f"w{k}", 1.0, rng, steps=False) for k in range(4)],
                      cfg)  # fmt: skip
    ti, _ = _corridor_walk("t", 1.1, rng, wifi_noise=3.0, scan_dt=2.0)
    cut = TraceInput(
        "cut", 20.0, StepTrack(ti.steps.t[ti.steps.t < 20], ti.steps.heading[ti.steps.t < 20]),
        [s for s in ti.scans if s[2] < 19.5],
    )  # fmt: skip
    full, part = walk_posteriors(model, ti, cfg), walk_posteriors(model, cut, cfg)
    assert np.allclose(full.alphas[:19], part.alphas[:19])
    assert not np.allclose(full.post[:19], part.post[:19])  # the smoother does look ahead


def test_mag_weight_learned_per_floor():
    """A field that tells the cells apart (and WiFi that barely does) earns a weight; a
    field unrelated to the position gets 0."""
    from oil.eval.mall import fit_floor

    cells = _corridor_floor()
    cfg = MallConfig(min_readings=1, magnetic=True, mag_weight_fit=True,
                     mag_weight_grid=(0.0, 1.0))  # fmt: skip

    def good(x, rng):
        return 45.0 + 8.0 * np.sin(x / 2.0) + 0.3 * rng.standard_normal(len(x))

    def noise(x, rng):
        return 45.0 + 8.0 * rng.standard_normal(len(x))

    for swap in (False, True):  # one half held out, or each half in turn
        got = {}
        for name, field in (("good", good), ("noise", noise)):
            rng = np.random.default_rng(3)
            walks = [_corridor_walk(f"w{k}", 1.0, rng, wifi_noise=8.0, scan_dt=4.0, field=field)
                     for k in range(8)]  # fmt: skip
            got[name] = fit_floor(cells, walks, replace(cfg, mag_fit_swap=swap)).mag_weight
        assert got == {"good": 1.0, "noise": 0.0}


def test_wifi_ap_noise_reaches_the_fused_emission(monkeypatch):
    import oil.eval.mall as mall
    from oil.matching.emission import fit_noise_emission

    seen = []

    def spy(half, noise, powers, *a):  # type: ignore[no-untyped-def]
        seen.append((noise.ap_ids, tuple(powers)))
        # the clean corridor keeps no weights: force the fitted ones to test the plumbing
        return replace(fit_noise_emission(half, noise, powers, *a), ap_noise=noise)

    monkeypatch.setattr(mall, "fit_noise_emission", spy)
    cells, pairs = _corridor_walks(6)
    cfg = MallConfig(min_readings=1)
    assert cfg.wifi_ap_noise == "none"  # the default
    base = mall.fit_floor(cells, pairs, cfg).wifi
    over = replace(cfg, wifi_ap_noise="ap", wifi_ap_noise_powers=(1.0,))
    model = mall.fit_floor(cells, pairs, over)
    m = model.wifi
    assert seen == [(("a", "b"), (1.0,))] and base.noise is None and m.noise is not None
    # the fused emission weighs the distance; floor scores and positions do not
    b = m.batch([(("a", "b"), np.array([-50.0, -60.0]))])
    assert not np.array_equal(m.emission_distance(b), m.sq_distance(b))
    assert np.array_equal(m.sq_distance(b), base.sq_distance(b))
    assert m.point_beta == base.point_beta
    est = mall.track(model, pairs[0][0], over)
    assert np.all(np.isfinite(est.smoothed))
    with pytest.raises(ValueError, match="wifi_ap_noise must be"):
        mall.fit_floor(cells, pairs, replace(cfg, wifi_ap_noise="yes"))
    with pytest.raises(ValueError, match="not combined"):
        mall.fit_floor(cells, pairs, replace(cfg, wifi_ap_noise="ap", wifi_mixture=True))


def _late_walk(name: str, late: float):
    """A corridor survey at 1 m/s, a scan a second: AP a (fading along x) heard ``late`` s
    before each scan, AP b on time; the phone side and the trace with its readings."""
    from oil.eval.mall import trace_input
    from oil.eval.mall_data import MallTrace

    e, at = np.empty(0), np.arange(600) / 50.0
    acc = np.c_[np.zeros(600), np.zeros(600), np.full(600, 9.81)]
    t = np.repeat(np.arange(1.0, 12.0), 2)
    seen = t - np.tile([late, 0.0], 11)
    rssi = np.where(np.tile([True, False], 11), -30 - 5 * seen, -80 + 5 * seen)
    tr = MallTrace(
        name, "F1", at, acc, e, np.empty((0, 3)), e, np.empty((0, 4)), t,
        np.tile(np.array(["a", "b"], dtype=object), 11), rssi, seen,
        np.array([0.0, 12.0]), np.array([[0.0, 0.0], [12.0, 0.0]]),
    )  # fmt: skip
    return trace_input(tr, MallConfig(min_readings=1)), tr


def test_reading_times_place_each_training_reading_where_it_was_heard():
    from scipy import sparse

    from oil.eval.mall import fit_floor
    from oil.fingerprint.cells import RouteCells

    xy = np.c_[np.arange(13.0), np.zeros(13)]
    i = np.r_[0:12, 1:13]
    adj = sparse.csr_matrix((np.ones(24, bool), (i, np.r_[1:13, 0:12])), shape=(13, 13))
    cells = RouteCells("F1", xy, np.zeros(13, int), xy[:, 0] / 12, np.full(13, "c"), adj, 1.0)
    cfg = MallConfig(min_readings=1, wifi_support=False)
    truth = 70 - 5 * xy[4:7, 0]  # AP a where it was heard, well inside the readings' span
    err = {}
    for late in (0.0, 2.0):
        train = [_late_walk(f"w{k}", late) for k in range(4)]
        a, b = (fit_floor(cells, train, replace(cfg, reading_times=rt)).fingerprints
                for rt in (False, True))  # fmt: skip
        err[late] = [float(np.abs(fp.mu[4:7, 0] - truth).max()) for fp in (a, b)]
        if late == 0.0:  # every reading heard at its scan's time: the same fingerprints
            assert np.array_equal(a.mu, b.mu)
    # 2 s late: at the scan's median heard time AP a is placed 1 m on (5 dB off); at its
    # own time where it was heard
    assert err[2.0][0] > 4.0 and err[2.0][1] < 0.5


def test_reading_bins_move_each_test_readings_share_to_its_own_bin():
    from oil.eval.mall import _example_corridor, fit_floor, walk_posteriors

    cells, walk = _example_corridor()
    cfg = MallConfig(min_readings=1)
    model = fit_floor(cells, [walk(f"w{i}") for i in range(4)], cfg)
    ti = walk("test")[0]
    base = walk_posteriors(model, ti, cfg)
    on = replace(cfg, reading_bins=True)
    # heard times unknown, or all at the scan's time: bit for bit the default
    same = replace(ti, heard=tuple(np.full(2, s[2]) for s in ti.scans))
    for t in (ti, same):
        wp = walk_posteriors(model, t, on)
        assert np.array_equal(wp.post, base.post) and np.array_equal(wp.alphas, base.alphas)
    # AP a heard 3 s before each scan: its evidence moves to an earlier bin
    late = replace(ti, heard=tuple(np.array([s[2] - 3.0, s[2]]) for s in ti.scans))
    wp = walk_posteriors(model, late, on)
    assert not np.allclose(wp.post, base.post)
    assert np.allclose(wp.post.sum(axis=1), 1.0)


def _cut_corridor():
    """:func:`_corridor_floor` with the link between x = 20 and 21 m missing: a walk along
    the whole corridor crosses where the network has no move (a wrong basin for a decoder
    that follows the moves only)."""
    cells = _corridor_floor()
    adj = cells.adjacency.tolil()
    adj[20, 21] = adj[21, 20] = False
    return replace(cells, adjacency=adj.tocsr())


def test_reset_leaves_a_wrong_basin_and_zero_is_the_plain_decode():
    from oil.eval.mall import fit_floor, fit_reset, point_estimates, walk_posteriors
    from oil.motion.pdr import PDRParams

    rng = np.random.default_rng(0)
    cfg = MallConfig(min_readings=1, pdr=PDRParams(stride=1.0))
    walks = [_corridor_walk(f"w{k}", 1.0, rng, wifi_noise=2.0) for k in range(4)]
    model = fit_floor(_cut_corridor(), walks, cfg)
    ti, tr = _corridor_walk("t", 1.0, rng, wifi_noise=2.0, scan_dt=2.0)
    plain = walk_posteriors(model, ti, cfg)
    for to in ("uniform", "wifi"):  # rho = 0: the plain decode, bit for bit
        zero = walk_posteriors(model, ti, replace(cfg, reset=0.0, reset_to=to))
        assert np.array_equal(zero.post, plain.post) and np.array_equal(zero.alphas, plain.alphas)

    def worst(wp):  # (smoothed, online) worst error beyond the gap, m
        late = tr.way_t >= 28
        out = []
        for p in (wp.post, wp.alphas):
            est, _ = point_estimates(p, model.cells.xy, cfg.local_radius, cfg.point)
            x = np.interp(tr.way_t[late], wp.times, est[:, 0])
            out.append(float(np.max(np.abs(x - tr.way_xy[late, 0]))))
        return out

    assert min(worst(plain)) > 10  # stuck at the gap's end
    for to in ("uniform", "wifi"):
        assert max(worst(walk_posteriors(model, ti, replace(cfg, reset=1e-3, reset_to=to)))) < 2
    rho, errs = fit_reset(model, walks[:2], replace(cfg, reset_grid=(0.0, 1e-3)))
    assert rho == 1e-3 and errs[1e-3] < errs[0.0] - 3
    fitted = fit_floor(_cut_corridor(), walks, replace(cfg, reset_fit=True, reset_grid=(0.0, 1e-3)))
    assert fitted.reset == 1e-3
    with pytest.raises(ValueError, match="reset_to"):
        walk_posteriors(model, ti, replace(cfg, reset=1e-3, reset_to="nowhere"))
    with pytest.raises(ValueError, match="bank"):
        walk_posteriors(model, ti, replace(cfg, reset=1e-3, walk_pdr="bank"))
