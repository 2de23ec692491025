"""Scatter-add kernels of the localize hot path (issue 16's on-device budget).

``np.bincount`` with weights costs ~17 instructions an element (a pass for the range, a
cast, the scatter) and needs its entries gathered into one array first; scipy's compiled
CSC matrix-vector loop, called directly (its private ``scipy.sparse._sparsetools``, as
:mod:`oil.matching.decode` does), adds the same products in the same order in ~9, and
reads runs of a larger array where they lie (:func:`run_sums`). :func:`row_sums` gives
the floats ``bincount`` gives; :func:`run_sums` the sums of its runs in the order it is
given them (``tests/oil/localize/test_kernels.py``). The numpy path is the fallback where
scipy's layout differs.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

import numpy as np

try:  # scipy's CSC product loop itself: ``y += A @ x`` without its checks
    _csc_matvec: Callable[..., None] | None = importlib.import_module(
        "scipy.sparse._sparsetools"
    ).csc_matvec
except (ImportError, AttributeError):  # pragma: no cover - another scipy layout
    _csc_matvec = None

_ONE = np.ones(1)


def row_sums(keys: np.ndarray, vals: np.ndarray, n: int) -> np.ndarray:
    """Each row of ``vals`` summed by ``keys``: ``out[r] = np.bincount(keys, vals[r], n)``
    (the same floats: the entries added in their order).

    Parameters
    ----------
    keys : ndarray of intp, shape (m,)
        Each entry's bin, ``0 <= keys < n``.
    vals : ndarray, shape (rows, m)
        Values (float32 values are summed as float64, as ``bincount`` does).
    n : int
        The number of bins.

    Returns
    -------
    ndarray, shape (rows, n)
        The sums.

    Examples
    --------
    >>> row_sums(np.array([1, 0, 1]), np.array([[1.0, 2.0, 3.0], [0.5, 0.0, 0.5]]), 2)
    array([[2., 4.],
           [0., 1.]])
    """
    v = np.asarray(vals, dtype=np.float64)
    out = np.zeros((v.shape[0], n))
    if _csc_matvec is None:  # pragma: no cover - the reference, where scipy's layout differs
        for r in range(v.shape[0]):  # (a handful of rows)
            out[r] = np.bincount(keys, weights=v[r], minlength=n)
        return out
    ptr = np.array([0, keys.size], dtype=np.intp)
    keys = np.asarray(keys, dtype=np.intp)
    for r in range(v.shape[0]):  # (a handful of rows: the device offsets)
        _csc_matvec(n, 1, ptr, keys, v[r], _ONE, out[r])
    return out


def key_sums(keys: np.ndarray, vals: np.ndarray, n: int) -> np.ndarray:
    """:func:`row_sums` of one row: ``np.bincount(keys, vals, n)``, the same floats.

    Parameters
    ----------
    keys : ndarray of intp, shape (m,)
        Each entry's bin, ``0 <= keys < n``.
    vals : ndarray of float64, shape (m,)
        The values.
    n : int
        The number of bins.

    Returns
    -------
    ndarray, shape (n,)
        The sums.

    Examples
    --------
    >>> key_sums(np.array([1, 0, 1]), np.array([1.0, 2.0, 3.0]), 3).tolist()
    [2.0, 4.0, 0.0]
    """
    if _csc_matvec is None:  # pragma: no cover - the reference, where scipy's layout differs
        return np.bincount(keys, weights=vals, minlength=n)
    out = np.zeros(n)
    _csc_matvec(n, 1, np.array([0, keys.size], dtype=np.intp), keys, vals, _ONE, out)
    return out


def run_sums(
    bounds: np.ndarray, rows: np.ndarray, vals: np.ndarray, xs: np.ndarray, out: np.ndarray
) -> None:
    """``out[rows[i]] += vals[i] * x[j]`` for the entries ``i`` of each run ``j``,
    ``bounds[2 j] <= i < bounds[2 j + 1]``, of the arrays ``rows`` / ``vals``, run after
    run, without gathering the runs: a CSC product whose columns are the runs and, between
    two runs, an empty column from the end of one back to the start of the next, so the
    runs must come in *decreasing* order (``bounds[2 j + 2] <= bounds[2 j + 1]``; e.g. the
    runs of a CSR's rows taken from the last to the first). Each ``out[r]`` gets its terms
    in the order of the runs. ``xs`` is :func:`spread` ``(x)``.

    Parameters
    ----------
    bounds : ndarray of intp, shape (2 m,)
        Each run's start and end, the runs in decreasing order (``m >= 1``).
    rows : ndarray of intp
        Each entry's row in ``out``.
    vals : ndarray of float64
        Each entry's value.
    xs : ndarray of float64, shape (2 m - 1,)
        Each run's factor at the even places, 0 between (:func:`spread`).
    out : ndarray of float64
        Added to in place (a contiguous array, e.g. a slice of a larger one).

    Examples
    --------
    >>> out = np.zeros(3)
    >>> rows, vals = np.array([0, 1, 2, 0]), np.array([1.0, 2.0, 3.0, 4.0])
    >>> run_sums(np.array([3, 4, 0, 2]), rows, vals, spread(np.array([10.0, 1.0])), out)
    >>> out.tolist()
    [41.0, 2.0, 0.0]
    """
    if _csc_matvec is None:  # pragma: no cover - the reference, where scipy's layout differs
        starts, ends, x = bounds[0::2], bounds[1::2], xs[0::2]
        runs = zip(starts.tolist(), ends.tolist(), strict=True)
        at = np.concatenate([np.arange(a, b) for a, b in runs])
        w = vals.take(at) * x.repeat(ends - starts)
        out += np.bincount(rows.take(at), weights=w, minlength=out.size)
        return
    _csc_matvec(out.size, xs.size, bounds, rows, vals, xs, out)


def spread(x: np.ndarray) -> np.ndarray:
    """:func:`run_sums`'s factors: ``x`` at the even places of ``2 x.size - 1``, 0 between
    (the empty columns').

    Parameters
    ----------
    x : ndarray of float64, shape (m,)
        Each run's factor (``m >= 1``).

    Returns
    -------
    ndarray, shape (2 m - 1,)

    Examples
    --------
    >>> spread(np.array([1.0, 2.0, 3.0])).tolist()
    [1.0, 0.0, 2.0, 0.0, 3.0]
    """
    xs = np.zeros(2 * x.size - 1)
    xs[0::2] = x
    return xs
