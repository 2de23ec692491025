"""Normalised signal-space distance between binds (thesis Eq. 3.2) and cluster linkage (Eq. 3.3).

    d_s(b^s, b^t) = [ (1/M) * sum_i (b^s_i - b^t_i)^2 ]^(1/2)          (Eq. 3.2)

with M the number of APs heard in *either* bind (components at the unheard value in both
binds contribute nothing and are not counted). Two binds that heard nothing have distance 0.
"""

from __future__ import annotations

import numpy as np

from oil.organic.bind_vector import UNHEARD_DBM


def signal_distance(a: np.ndarray, b: np.ndarray, unheard: float = UNHEARD_DBM) -> float:
    """Eq. 3.2 between two bind vectors.

    Parameters
    ----------
    a, b : array (n_aps,)
        Bind vectors in dBm over the same APs, ``unheard`` where an AP was not heard.
    unheard : float, default=-100
        The value of an unheard AP.

    Returns
    -------
    float
        The root mean squared difference over the APs heard in either bind (0 if none).

    Examples
    --------
    >>> a = np.array([-40.0, -100.0, -70.0])
    >>> b = np.array([-50.0, -60.0, -100.0])
    >>> round(signal_distance(a, b), 2)  # sqrt((10² + 40² + 30²) / 3)
    29.44
    """
    return float(pairwise_signal_distance(np.atleast_2d(a), np.atleast_2d(b), unheard)[0, 0])


def signal_stats(x: np.ndarray, unheard: float = UNHEARD_DBM) -> tuple[np.ndarray, np.ndarray]:
    """Per-row ``(sum of squared shifted RSSI, number of heard APs)``, reusable across calls.

    Parameters
    ----------
    x : array (n, n_aps) or (n_aps,)
        Bind vectors in dBm.
    unheard : float, default=-100
        The value of an unheard AP (shifted to 0).

    Returns
    -------
    sq, heard : arrays (n,)
        The norms :func:`pairwise_signal_distance` takes as ``y_stats``.

    Examples
    --------
    >>> sq, heard = signal_stats(np.array([[-40.0, -100.0], [-100.0, -100.0]]))
    >>> sq.tolist(), heard.tolist()
    ([3600.0, 0.0], [1.0, 0.0])
    """
    xs = np.maximum(np.atleast_2d(x) - unheard, 0.0)
    return (xs * xs).sum(1), (xs > 0).sum(1).astype(float)


def pairwise_signal_distance(
    x: np.ndarray,
    y: np.ndarray | None = None,
    unheard: float = UNHEARD_DBM,
    y_stats: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Matrix of Eq. 3.2 distances between rows of ``x`` (n, k) and rows of ``y`` (m, k).

    Vectorised as ``|x'|^2 + |y'|^2 - 2 x'.y'`` on values shifted so an unheard AP is 0,
    and ``M = |h_x| + |h_y| - h_x.h_y`` from the heard masks. The cross terms only need
    the columns ``x`` heard; ``y_stats`` (from :func:`signal_stats`) saves the full pass
    over ``y`` when the same ``y`` is reused.

    Parameters
    ----------
    x : array (n, k)
        Bind vectors in dBm.
    y : array (m, k), optional
        Other bind vectors over the same APs; default ``x`` (zero diagonal).
    unheard : float, default=-100
        The value of an unheard AP.
    y_stats : (array (m,), array (m,)), optional
        :func:`signal_stats` of ``y``.

    Returns
    -------
    array (n, m)

    Examples
    --------
    >>> x = np.array([[-40.0, -100.0], [-50.0, -60.0]])
    >>> pairwise_signal_distance(x).round(2).tolist()
    [[0.0, 29.15], [29.15, 0.0]]
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    same = y is None
    y = x if same else np.atleast_2d(np.asarray(y, dtype=float))
    cols = np.flatnonzero((x > unheard).any(axis=0))
    xs = np.maximum(x[:, cols] - unheard, 0.0)
    ys = np.maximum(y[:, cols] - unheard, 0.0)
    hx = (xs > 0).astype(float)
    hy = (ys > 0).astype(float)
    ysq, yh = signal_stats(y, unheard) if y_stats is None else y_stats
    sq = (xs * xs).sum(1)[:, None] + ysq[None, :] - 2.0 * xs @ ys.T
    m = hx.sum(1)[:, None] + yh[None, :] - hx @ hy.T
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.sqrt(np.maximum(sq, 0.0) / m)
    d[m == 0] = 0.0
    if same:
        np.fill_diagonal(d, 0.0)
    return d


def average_linkage(x: np.ndarray, y: np.ndarray, unheard: float = UNHEARD_DBM) -> float:
    """Eq. 3.3: mean Eq. 3.2 distance over all pairs between two clusters of binds.

    Parameters
    ----------
    x, y : arrays (n, k), (m, k)
        The two clusters' bind vectors.
    unheard : float, default=-100
        The value of an unheard AP.

    Returns
    -------
    float
        ``inf`` when a cluster is empty.

    Examples
    --------
    >>> x = np.array([[-40.0, -100.0], [-50.0, -60.0]])
    >>> round(average_linkage(x[:1], x), 2)  # (0 + 29.15) / 2
    14.58
    """
    if len(x) == 0 or len(y) == 0:
        return float("inf")
    return float(pairwise_signal_distance(x, y, unheard).mean())
