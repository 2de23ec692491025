import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oil.motion.features import (
    DISCRETE,
    EQUAL,
    LOG,
    SYMMETRIC,
    Binner,
    FeatureConfig,
    FeatureTable,
    attributes,
    extract,
    frame_centres,
    labels_at,
)
from oil.motion.sensor_log import SensorLog, Stream


def _log(seconds=20.0, rate=50.0, gyro=True, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(0, seconds, 1 / rate)
    acc = np.tile([0.0, 0.0, 9.81], (len(t), 1)) + rng.normal(0, 0.3, (len(t), 3))
    acc[:, 2] += 2.0 * np.sin(2 * np.pi * 1.8 * t) * (t > seconds / 2)
    g = Stream(t, rng.normal(0, 0.01, (len(t), 3))) if gyro else None
    return SensorLog(Stream(t, acc), g)


def test_frames_and_columns():
    log = _log()
    tab = extract(log, FeatureConfig(feature_set="thesis"))
    assert tab.n_frames == len(frame_centres(log)) == int(log.duration * 3)
    names = set(tab.names)
    for tau in (1, 2, 4, 8, 16):
        assert f"acc_var@{tau}" in names and f"yaw_mean@{tau}" in names
    for tau in (4, 8, 16):
        assert f"pres_net@{tau}" in names and f"acc_updown@{tau}" in names
    assert "pres_net@1" not in names and "acc_updown@2" not in names
    # barometer missing -> NaN, gyroscope present -> finite
    j = tab.names.index("pres_net@8")
    assert np.isnan(tab.values[:, j]).all()
    assert np.isfinite(tab.values[:, tab.names.index("yaw_mean@4")]).all()


def test_missing_gyro_disables_its_features_only():
    tab = extract(_log(gyro=False))
    j = tab.names.index("yaw_mean@4")
    assert np.isnan(tab.values[:, j]).all()
    assert np.isfinite(tab.values[:, tab.names.index("acc_var@4")]).all()


def test_gait_raises_variance_and_spectral_peak():
    tab = extract(_log())
    v = tab.values[:, tab.names.index("acc_var@8")]
    n = tab.n_frames
    assert v[int(0.8 * n) :].mean() > 10 * v[: int(0.3 * n)].mean()
    pf = tab.values[:, tab.names.index("acc_peakf@16")] * 0.5
    assert np.median(pf[int(0.8 * n) :]) == pytest.approx(2.0, abs=0.5)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=20, max_size=200),
    st.sampled_from([EQUAL, SYMMETRIC, LOG]),
    st.integers(2, 9),
)
def test_binning_invariants(values, kind, n_bins):
    x = np.array(values)
    tab = FeatureTable(("f@1",), (kind,), x[:, None], np.arange(len(x), dtype=float))
    b = Binner(n_bins).fit([tab])
    bins = b.transform(tab)[:, 0]
    assert bins.min() >= 0 and bins.max() <= n_bins - 1
    order = np.argsort(x, kind="stable")
    assert (np.diff(bins[order]) >= 0).all()  # monotone in the value
    edges = np.array(b.edges_["f@1"])
    assert len(edges) == n_bins - 1 and (np.diff(edges) >= 0).all()
    if kind == SYMMETRIC:
        np.testing.assert_allclose(edges, -edges[::-1], atol=1e-9 * (1 + abs(edges).max()))
        # the middle of the symmetric range: the middle bin (odd n); for even n, 0 is the
        # middle edge, with the bins n/2 - 1 and n/2 on either side of it
        a = max(float(np.abs(np.percentile(x, [5, 95])).max()), 1e-12)  # half-range (fit)
        probe = np.array([[-1e-3 * a], [0.0], [1e-3 * a]])
        got = b.transform(FeatureTable(("f@1",), (kind,), probe, np.zeros(3)))[:, 0].tolist()
        h = n_bins // 2
        if n_bins % 2:
            assert got == [h, h, h]
        else:
            assert got[0] == h - 1 and got[2] == h and got[1] in (h - 1, h)
    # the 5th-95th percentile range is split equally
    lo, hi = np.percentile(x, [5, 95])
    if kind == EQUAL and hi > lo:
        np.testing.assert_allclose(np.diff(edges), (hi - lo) / n_bins, rtol=1e-6, atol=1e-9)


def test_binner_missing_and_discrete_and_round_trip():
    vals = np.array([[0.0, 1.0], [np.nan, 3.0], [2.0, 2.0]])
    tab = FeatureTable(("a@1", "b@4"), (EQUAL, DISCRETE), vals, np.arange(3.0))
    b = Binner().fit([tab])
    out = b.transform(tab)
    assert out[1, 0] == -1 and list(out[:, 1]) == [1, 3, 2]
    b2 = Binner.from_dict(b.to_dict())
    np.testing.assert_array_equal(b2.transform(tab), out)
    attrs = attributes(tab.names, out)
    assert (
        attrs[0][0] == "bias"
        and "a@1=0" in attrs[0]
        and not any(a.startswith("a@1") for a in attrs[1])
    )


def test_labels_at_nearest_sample():
    t = np.array([0.0, 1.0, 2.0])
    lab = np.array(["a", "b", "c"], dtype=object)
    assert list(labels_at(t, lab, np.array([0.4, 0.6, 1.9, 5.0]))) == ["a", "b", "c", "c"]


def test_ablation_windows_config():
    tab = extract(_log(), FeatureConfig(windows=(1,), long_windows=(4,), feature_set="thesis"))
    assert {n.rsplit("@", 1)[1] for n in tab.names} == {"1", "4"}
    with pytest.raises(ValueError):
        FeatureConfig(feature_set="nope")


def _posture_change_log(tilt_deg: float) -> SensorLog:
    """12 s at rest, 3 s of movement while tilting about x by ``tilt_deg``, 12 s at rest."""
    rng = np.random.default_rng(3)
    t = np.arange(0, 27, 0.02)
    ang = np.radians(tilt_deg) * np.clip((t - 12) / 3, 0, 1)
    up = np.stack([np.zeros_like(t), np.sin(ang), np.cos(ang)], axis=1)
    moving = (t > 12) & (t < 15)
    acc = 9.81 * up + rng.normal(0, 0.02, (len(t), 3))
    acc[moving] += 2.0 * np.sin(2 * np.pi * 2 * t[moving])[:, None]
    return SensorLog(Stream(t, acc))


@pytest.mark.parametrize("tilt", [25.0, -25.0])
def test_rest_change_measures_the_posture_change(tilt):
    tab = extract(_posture_change_log(tilt), FeatureConfig())
    ang = tab.values[:, tab.names.index("rest_change@1")]
    dy = tab.values[:, tab.names.index("rest_change_y@1")]
    first, second = tab.frame_t < 10, tab.frame_t > 18
    assert np.isnan(ang[first]).all()  # no earlier rest to compare with
    assert np.nanmedian(ang[second]) == pytest.approx(abs(tilt), abs=4.0)
    assert np.sign(np.nanmedian(dy[second])) == np.sign(tilt)  # which way it tilted
    off = extract(_posture_change_log(tilt), FeatureConfig(rest_change=False))
    assert "rest_change@1" not in off.names
