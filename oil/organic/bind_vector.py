"""A bind as a signal-strength vector (thesis §3.2.1).

A bind is the set of WiFi scans a user associated with one space. In signal space it is a
vector with one component per access point: the mean RSSI of that AP over the bind's scans,
and a fixed -100 dBm for APs the bind never heard (range, channel collision, missed scans).

Scans come either as a dense array (``n_scans x n_aps``, NaN where an AP was not heard) or
as mappings ``{ap_id: rssi}``; :class:`ApColumns` turns AP identifiers into stable columns
so all binds of a building live in one matrix (the one interning of APs in OIL).
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

UNHEARD_DBM: float = -100.0  # §3.2.1: value for APs with no signal in the bind's scans


def bind_vector(scans: np.ndarray, unheard: float = UNHEARD_DBM) -> np.ndarray:
    """Mean RSSI per AP over a bind's scans (§3.2.1).

    Parameters
    ----------
    scans : array (n_scans, n_aps)
        RSSI in dBm, NaN where the AP was not heard in that scan.
    unheard : float, default=-100
        Value of APs heard in none of the scans.

    Returns
    -------
    array (n_aps,)

    Examples
    --------
    >>> bind_vector(np.array([[-50.0, np.nan], [-60.0, np.nan]])).tolist()
    [-55.0, -100.0]
    """
    scans = np.atleast_2d(np.asarray(scans, dtype=float))
    heard = ~np.isnan(scans)
    n = heard.sum(axis=0)
    total = np.where(heard, scans, 0.0).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = total / n
    return np.where(n > 0, mean, unheard)


def bind_vectors(
    scans: np.ndarray, groups: np.ndarray, unheard: float = UNHEARD_DBM
) -> tuple[np.ndarray, np.ndarray]:
    """Bind vectors of many binds at once: ``groups[i]`` is the bind of scan row ``i``.

    Vectorised with ``np.add.at`` (no loop over binds).

    Parameters
    ----------
    scans : array (n_scans, n_aps)
        RSSI in dBm, NaN where the AP was not heard in that scan.
    groups : array (n_scans,)
        The bind of each scan.
    unheard : float, default=-100
        Value of APs a bind heard in none of its scans.

    Returns
    -------
    group_ids : ndarray
        One per distinct group, sorted.
    vectors : ndarray, shape (n_groups, n_aps)
        The mean dBm of each AP over the scans that heard it (§3.2.1).

    Examples
    --------
    >>> scans = np.array([[-50.0, np.nan], [-60.0, -80.0], [np.nan, -40.0]])
    >>> ids, vectors = bind_vectors(scans, np.array([7, 7, 3]))
    >>> ids.tolist(), vectors.tolist()
    ([3, 7], [[-100.0, -40.0], [-55.0, -80.0]])
    """
    scans = np.asarray(scans, dtype=float)
    ids, inv = np.unique(np.asarray(groups), return_inverse=True)
    heard = ~np.isnan(scans)
    n = np.zeros((len(ids), scans.shape[1]))
    total = np.zeros_like(n)
    np.add.at(n, inv, heard)
    np.add.at(total, inv, np.where(heard, scans, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = total / n
    return ids, np.where(n > 0, mean, unheard)


#: A sparse bind vector: (AP column ids, dBm), as :meth:`ApColumns.vector` makes it.
SparseVector = tuple[np.ndarray, np.ndarray]
EMPTY_VECTOR: SparseVector = (np.zeros(0, dtype=np.int64), np.zeros(0))


class ApColumns:
    """Stable column numbers for AP identifiers (BSSIDs), handed out once each, in order
    of first sight; safe to share between threads.

    Examples
    --------
    >>> cols = ApColumns()
    >>> cols.columns(["a", "b", "a"]).tolist()
    [0, 1, 0]
    >>> len(cols)
    2
    """

    def __init__(self) -> None:
        self._col: dict[str, int] = {}
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._col)

    def columns(self, aps: Iterable[str]) -> np.ndarray:
        """The columns of ``aps`` (new APs get the next free columns)."""
        aps = list(aps)
        col = self._col
        with self._lock:
            return np.fromiter(
                (col.setdefault(a, len(col)) for a in aps), dtype=np.int64, count=len(aps)
            )

    def column(self, ap: str) -> int:
        """The column of a known AP (KeyError if never seen)."""
        return self._col[ap]

    def vector(self, mean: Mapping[str, float] | None) -> SparseVector:
        """A bind vector ``{ap: dBm}`` as (columns, values)."""
        if not mean:
            return EMPTY_VECTOR
        return self.columns(mean), np.fromiter(mean.values(), dtype=float, count=len(mean))


def scans_bind_vector(
    aps: ApColumns, scans: Sequence[Mapping[str, float]], unheard: float = UNHEARD_DBM
) -> np.ndarray:
    """The bind vector of scans given as ``{ap: rssi}`` mappings, over all of ``aps``'s
    columns (APs not seen before get new columns, so later vectors may be longer).

    Parameters
    ----------
    aps : ApColumns
    scans : sequence of mapping of str to float
    unheard : float, default -100

    Returns
    -------
    ndarray, shape (len(aps),)

    Examples
    --------
    >>> aps = ApColumns()
    >>> scans_bind_vector(aps, [{"a": -50.0}, {"a": -60.0, "b": -70.0}]).tolist()
    [-55.0, -70.0]
    >>> scans_bind_vector(aps, [{"c": -40.0}]).tolist()
    [-100.0, -100.0, -40.0]
    """
    cols = [aps.columns(s) for s in scans]
    dense = np.full((max(len(scans), 1), len(aps)), np.nan)
    for row, (s, c) in enumerate(zip(scans, cols, strict=True)):
        if s:
            dense[row, c] = np.fromiter(s.values(), dtype=float, count=len(s))
    return bind_vector(dense, unheard)
