"""Bind vectors as rows of one dense matrix over interned access points (§3.2.1).

The erroneous-bind filter compares bind vectors over the union of the APs they heard,
-100 dBm where a bind did not hear an AP (§3.2.1). :class:`~oil.organic.bind_vector.ApColumns`
gives every AP identifier a stable column; :func:`dense_bind_matrix` lays sparse bind
vectors out over the union of their columns; :class:`BindMatrix` is a growable matrix of
bind vectors with each row's :func:`~oil.organic.signal_distance.signal_stats` (the norms of
Eq. 3.2) kept beside it, so a filter's inputs are array slices.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from oil.organic.bind_vector import UNHEARD_DBM, ApColumns, SparseVector
from oil.organic.signal_distance import signal_stats


def dense_bind_matrix(vectors: Sequence[SparseVector], unheard: float = UNHEARD_DBM) -> np.ndarray:
    """Sparse bind vectors as rows over the union of their columns (in column order),
    ``unheard`` where a bind did not hear an AP (§3.2.1).

    Parameters
    ----------
    vectors : sequence of (columns, dBm)
        Sparse bind vectors (:meth:`ApColumns.vector`).
    unheard : float, default -100

    Returns
    -------
    ndarray, shape (len(vectors), n_columns)

    Examples
    --------
    >>> a = (np.array([3, 5]), np.array([-40.0, -70.0]))
    >>> b = (np.array([5]), np.array([-60.0]))
    >>> dense_bind_matrix([a, b]).tolist()
    [[-40.0, -70.0], [-100.0, -60.0]]
    """
    if not vectors:
        return np.full((0, 0), unheard)
    lens = np.fromiter((len(v[0]) for v in vectors), dtype=np.int64, count=len(vectors))
    cols = np.concatenate([v[0] for v in vectors])
    vals = np.concatenate([v[1] for v in vectors])
    uniq, local = np.unique(cols, return_inverse=True)
    mat = np.full((len(vectors), len(uniq)), unheard)
    mat[np.repeat(np.arange(len(vectors)), lens), local.ravel()] = vals
    return mat


class BindMatrix:
    """A growable dense matrix of bind vectors over its own AP columns, with each row's
    ``signal_stats`` (sum of squared shifted dBm, heard count), so Eq. 3.2 distances to
    its rows need no recomputation of their norms.

    Parameters
    ----------
    rows, cols : int, default 256 and 16
        Initial capacity (doubled as needed).
    unheard : float, default -100

    Examples
    --------
    >>> m = BindMatrix()
    >>> m.add({"a": -40.0}), m.add({"b": -60.0, "a": -50.0})
    (0, 1)
    >>> m.rows([1, 0]).tolist()
    [[-50.0, -60.0], [-40.0, -100.0]]
    >>> m.sq[:2].tolist(), m.nh[:2].tolist()
    ([3600.0, 4100.0], [1.0, 2.0])
    """

    def __init__(self, rows: int = 256, cols: int = 16, unheard: float = UNHEARD_DBM) -> None:
        self.unheard = unheard
        self.aps = ApColumns()
        self.mat = np.full((rows, cols), unheard)
        self.sq = np.zeros(rows)
        self.nh = np.zeros(rows)
        self.n = 0

    def _grow(self, n_cols: int) -> None:
        rows, cols = self.mat.shape
        if self.n == rows:
            grown = np.full((2 * rows, cols), self.unheard)
            grown[:rows] = self.mat
            self.mat = grown
            self.sq = np.concatenate([self.sq, np.zeros(rows)])
            self.nh = np.concatenate([self.nh, np.zeros(rows)])
        if n_cols > cols:
            grown = np.full((self.mat.shape[0], max(2 * cols, n_cols)), self.unheard)
            grown[:, :cols] = self.mat
            self.mat = grown

    def add(self, mean: Mapping[str, float] | None) -> int:
        """Append a bind vector ``{ap: dBm}``; its row."""
        cols = self.aps.columns(mean or ())
        self._grow(len(self.aps))
        r = self.n
        if mean:
            self.mat[r, cols] = np.fromiter(mean.values(), float, len(mean))
            sq, nh = signal_stats(self.mat[r], self.unheard)
            self.sq[r], self.nh[r] = float(sq[0]), float(nh[0])
        self.n += 1
        return r

    def rows(self, rows: Sequence[int] | np.ndarray) -> np.ndarray:
        """The vectors of ``rows`` over every column of the matrix."""
        return self.mat[np.asarray(rows, dtype=np.int64), : len(self.aps)]
