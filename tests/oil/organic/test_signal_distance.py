import numpy as np
import pytest

from oil.organic.bind_vector import ApColumns, bind_vector, bind_vectors, scans_bind_vector
from oil.organic.signal_distance import (
    average_linkage,
    pairwise_signal_distance,
    signal_distance,
    signal_stats,
)


def test_eq32_hand_example():
    # APs heard in either bind: 1, 2, 3 (M = 3); AP 4 heard by none is ignored.
    a = np.array([-50.0, -100.0, -70.0, -100.0])
    b = np.array([-60.0, -80.0, -100.0, -100.0])
    expected = np.sqrt((10**2 + 20**2 + 30**2) / 3)
    assert signal_distance(a, b) == pytest.approx(expected)


def test_eq32_shared_aps_only():
    a = np.array([-50.0, -60.0])
    b = np.array([-53.0, -64.0])
    assert signal_distance(a, b) == pytest.approx(np.sqrt((9 + 16) / 2))


def test_empty_binds_have_zero_distance():
    assert signal_distance(np.full(3, -100.0), np.full(3, -100.0)) == 0.0


def test_pairwise_matches_scalar_and_stats():
    rng = np.random.default_rng(1)
    x = rng.uniform(-95, -30, (6, 9))
    x[x < -75] = -100
    y = rng.uniform(-95, -30, (4, 9))
    y[y < -75] = -100
    d = pairwise_signal_distance(x, y)
    for i in range(6):
        for j in range(4):
            hx, hy = x[i] > -100, y[j] > -100
            m = (hx | hy).sum()
            ref = np.sqrt(((x[i] - y[j]) ** 2).sum() / m) if m else 0.0
            assert d[i, j] == pytest.approx(ref)
    np.testing.assert_allclose(d, pairwise_signal_distance(x, y, y_stats=signal_stats(y)))
    dxx = pairwise_signal_distance(x)
    np.testing.assert_allclose(dxx, dxx.T, atol=1e-9)
    assert np.all(np.diag(dxx) == 0)


def test_average_linkage_eq33():
    x = np.array([[-50.0, -60.0], [-52.0, -60.0]])
    y = np.array([[-70.0, -60.0]])
    assert average_linkage(x, y) == pytest.approx((np.sqrt(400 / 2) + np.sqrt(324 / 2)) / 2)


def test_bind_vector_means_heard_and_unheard_is_minus_100():
    scans = np.array([[-50.0, np.nan, np.nan], [-60.0, -70.0, np.nan]])
    np.testing.assert_allclose(bind_vector(scans), [-55.0, -70.0, -100.0])


def test_bind_vectors_grouped():
    scans = np.array([[-50.0, np.nan], [-60.0, -80.0], [np.nan, -40.0]])
    ids, v = bind_vectors(scans, np.array([7, 7, 3]))
    assert ids.tolist() == [3, 7]
    np.testing.assert_allclose(v, [[-100.0, -40.0], [-55.0, -80.0]])


def test_scans_bind_vector_grows_the_columns():
    aps = ApColumns()
    v1 = scans_bind_vector(aps, [{"a": -50}, {"a": -60, "b": -70}])
    v2 = scans_bind_vector(aps, [{"c": -40}, {}])
    assert v1.tolist() == [-55.0, -70.0]
    assert v2.tolist() == [-100.0, -100.0, -40.0]
    assert aps.columns(["c", "b", "a"]).tolist() == [2, 1, 0]
    assert scans_bind_vector(aps, []).tolist() == [-100.0, -100.0, -100.0]
