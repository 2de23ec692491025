"""The scatter-add kernels of the localize hot path: the same floats as ``np.bincount``."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oil.localize import kernels
from oil.localize.hybrid import ScanKNN
from oil.localize.kernels import key_sums, row_sums, run_sums, spread


@pytest.fixture(params=["scipy", "numpy"])
def kernel(request, monkeypatch):
    """Each test on scipy's compiled loop and on the numpy fallback."""
    if request.param == "numpy":
        monkeypatch.setattr(kernels, "_csc_matvec", None)
    return request.param


def test_the_compiled_loop_is_there() -> None:
    # the scipy of constraints.txt has it; without it the numpy fallback runs (slower)
    assert kernels._csc_matvec is not None


def test_row_sums_are_bincounts_of_each_row_in_float64(kernel: str) -> None:
    rng = np.random.default_rng(3)
    keys = rng.integers(0, 7, 50).astype(np.intp)
    vals = rng.normal(size=(3, 50)).astype(np.float32)
    got = row_sums(keys, vals, 9)
    assert got.shape == (3, 9) and got.dtype == np.float64
    for r in range(3):
        np.testing.assert_array_equal(got[r], np.bincount(keys, weights=vals[r], minlength=9))
    assert got[:, 7:].tolist() == [[0.0, 0.0]] * 3  # bins no key reaches
    one = key_sums(keys, vals[1].astype(np.float64), 9)
    np.testing.assert_array_equal(one, np.bincount(keys, weights=vals[1], minlength=9))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_run_sums_add_the_runs_in_place_in_their_order(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_entries, n = int(rng.integers(1, 40)), int(rng.integers(1, 9))
    rows = rng.integers(0, n, n_entries).astype(np.intp)
    vals = rng.normal(size=n_entries)
    # disjoint runs (some empty) taken from the last to the first
    cuts = np.sort(rng.integers(0, n_entries + 1, 2 * int(rng.integers(1, 6))))
    starts, ends = cuts[0::2][::-1].copy(), cuts[1::2][::-1].copy()
    x = rng.normal(size=starts.size)
    at = np.concatenate([np.arange(a, b) for a, b in zip(starts, ends, strict=True)])
    want = np.bincount(rows[at], weights=vals[at] * x.repeat(ends - starts), minlength=n)
    for name in ("scipy", "numpy"):
        big = np.full(n + 4, 0.5)
        saved = kernels._csc_matvec
        if name == "numpy":
            kernels._csc_matvec = None
        try:
            bounds = np.c_[starts, ends].ravel().astype(np.intp)
            run_sums(bounds, rows, vals, spread(x), big[2 : 2 + n])  # a slice: in place
        finally:
            kernels._csc_matvec = saved
        np.testing.assert_allclose(big[2 : 2 + n], 0.5 + want, rtol=0, atol=1e-12)
        assert big[:2].tolist() == [0.5, 0.5] and big[2 + n :].tolist() == [0.5, 0.5]


def test_run_sums_on_zeros_are_the_bincount_of_the_runs_exactly(kernel: str) -> None:
    rows = np.array([0, 1, 2, 0, 2, 1], dtype=np.intp)
    vals = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    out = np.zeros(3)
    # the runs of "APs" 2 and 0 of a CSR with runs [0, 3), [3, 5), [5, 6)
    run_sums(np.array([5, 6, 0, 3]), rows, vals, spread(np.array([10.0, 100.0])), out)
    assert out.tolist() == [100.0, 260.0, 300.0]


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 3))
def test_knn_similarity_is_the_dense_cosine_numerator(seed: int, n_groups: int) -> None:
    # each scan's similarity: the sum over the heard APs of q_a * v_a (v the scan's unit
    # vector rounded to float32), whatever the order in which the CSR runs are summed
    rng = np.random.default_rng(seed)
    x = np.where(rng.random((30, 8)) < 0.5, np.nan, rng.uniform(-100, -30, (30, 8)))
    x[:, 0] = rng.uniform(-90, -40, 30)
    groups = rng.integers(0, n_groups, 30)
    knn = ScanKNN().fit(x, rng.uniform(0, 10, (30, 2)), groups, n_groups=n_groups)
    cols = rng.permutation(8)[: int(rng.integers(1, 9))].astype(np.intp)
    q = knn.encode(rng.uniform(-95, -35, cols.size))
    v = np.nan_to_num(x + 105.0, nan=0.0)
    v = (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32).astype(float)
    for g in range(n_groups):
        want = v[groups == g][:, cols] @ q
        np.testing.assert_allclose(knn.group_similarity(cols.tolist(), q, g), want, rtol=1e-12)
