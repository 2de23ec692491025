"""Per-bind features and the trimmed count arithmetic of the wire form (§2.3.2).

A bind's scans are summarised once (:func:`features_from_readings`): the mean dBm per AP
(its bind vector, §3.2.1) and its counts on the 1 dB grid. Counts per AP are trimmed to
``[first_bin, c_first, ..., c_last]`` (the :mod:`oil.fingerprint.wire` ``counts``
encoding), and a space's fingerprint is the sum of its binds' counts (:func:`sum_counts`:
adding a bind updates only its space's counts, §2.3.2).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from oil.fingerprint.estimators import RSSIGrid

#: The grid every stored count lives on (-110..0 dBm, what real phones report, Table 4.2).
GRID = RSSIGrid()


def trim(row: np.ndarray) -> list[int]:
    """``[first_bin, c_first, ..., c_last]`` of a dense count row (``[0]`` if empty).

    Parameters
    ----------
    row : ndarray of int
        Counts per bin of :data:`GRID`.

    Returns
    -------
    list of int

    Examples
    --------
    >>> trim(np.array([0, 0, 2, 0, 1, 0]))
    [2, 2, 0, 1]
    """
    nz = np.flatnonzero(row)
    if nz.size == 0:
        return [0]
    lo, hi = int(nz[0]), int(nz[-1])
    return [lo, *(int(v) for v in row[lo : hi + 1])]


def untrim(enc: Sequence[int], n_bins: int = GRID.n_bins) -> np.ndarray:
    """The dense count row of a trimmed one (ValueError if it does not fit the grid).

    Parameters
    ----------
    enc : sequence of int
        ``[first_bin, c_first, ..., c_last]``.
    n_bins : int
        The grid's size (:data:`GRID`'s by default).

    Returns
    -------
    ndarray of int64

    Examples
    --------
    >>> untrim([2, 2, 0, 1], 6).tolist()
    [0, 0, 2, 0, 1, 0]
    """
    row = np.zeros(n_bins, dtype=np.int64)
    lo = int(enc[0])
    vals = np.asarray(enc[1:], dtype=np.int64)
    if lo < 0 or lo + len(vals) > n_bins:
        raise ValueError(f"AP counts {list(enc[:3])}... do not fit a grid of {n_bins} bins")
    row[lo : lo + len(vals)] = vals
    return row


def add_trimmed(a: list[int], b: Sequence[int]) -> list[int]:
    """Two trimmed rows added (the result possibly with zero ends: see :func:`retrim`).

    Parameters
    ----------
    a, b : sequence of int
        Trimmed rows; ``a`` is returned as is when ``b`` is empty.

    Returns
    -------
    list of int

    Examples
    --------
    >>> add_trimmed([2, 1], [4, 3, 1])  # bins 2 and 4-5
    [2, 1, 0, 3, 1]
    >>> add_trimmed([0], [5, 2])
    [5, 2]
    """
    na, nb = len(a) - 1, len(b) - 1
    if nb <= 0:
        return a
    if na <= 0:
        return list(b)
    la, lb = int(a[0]), int(b[0])
    lo = min(la, lb)
    row = [0] * (max(la + na, lb + nb) - lo)
    for i in range(na):
        row[la - lo + i] += a[1 + i]
    for i in range(nb):
        row[lb - lo + i] += b[1 + i]
    return [lo, *row]


def retrim(enc: list[int]) -> list[int]:
    """A trimmed row without zero counts at its ends.

    Parameters
    ----------
    enc : list of int

    Returns
    -------
    list of int
        ``[0]`` when every count is zero.

    Examples
    --------
    >>> retrim([3, 0, 1, 0])
    [4, 1]
    """
    a, b = 1, len(enc) - 1
    while a <= b and not enc[a]:
        a += 1
    if a > b:
        return [0]
    while not enc[b]:
        b -= 1
    return [int(enc[0]) + a - 1, *map(int, enc[a : b + 1])]


def sum_counts(parts: Iterable[dict[str, list[int]]]) -> dict[str, list[int]]:
    """Sum trimmed count dictionaries AP by AP, APs sorted (plain lists: a fingerprint
    has tens of APs of tens of bins, where array set-up per AP costs more than the sums).

    Parameters
    ----------
    parts : iterable of dict of str to list of int
        Trimmed counts per AP, e.g. the binds of one space.

    Returns
    -------
    dict of str to list of int

    Examples
    --------
    >>> sum_counts([{"a": [2, 1]}, {"a": [3, 1], "b": [0, 4]}])
    {'a': [2, 1, 1], 'b': [0, 4]}
    """
    acc: dict[str, list[int]] = {}
    for part in parts:
        for ap, enc in part.items():
            cur = acc.get(ap)
            acc[ap] = list(enc) if cur is None else add_trimmed(cur, enc)
    return {ap: retrim(acc[ap]) for ap in sorted(acc)}


@dataclass(frozen=True, slots=True)
class Readings:
    """A bind's readings as parallel columns.

    Parameters
    ----------
    scan_ids : sequence of int
        The scan of each reading.
    bssids : sequence of str
        Its AP.
    rssi : sequence of float
        Its dBm.
    n_scans : int
        The bind's scans, those that heard nothing included.

    Examples
    --------
    >>> r = Readings([1, 1, 2], ["a", "b", "a"], [-60.0, -70.0, -62.0], n_scans=3)
    >>> features_from_readings(r).n_scans
    3
    """

    scan_ids: Sequence[int]
    bssids: Sequence[str]
    rssi: Sequence[float]
    n_scans: int


@dataclass(frozen=True, slots=True)
class Features:
    """A bind's summary (:func:`features_from_readings`).

    Parameters
    ----------
    n_scans : int
    mean : dict of str to float
        Mean dBm per AP: the bind vector of §3.2.1.
    counts : dict of str to list of int
        Trimmed 1 dB counts per AP on :data:`GRID`.

    Examples
    --------
    >>> f = Features(2, {"a": -61.0}, {"a": [49, 1, 0, 1]})
    >>> untrim(f.counts["a"])[49:52].tolist()  # -61 dBm and -59 dBm, one scan each
    [1, 0, 1]
    """

    n_scans: int
    mean: dict[str, float]
    counts: dict[str, list[int]]


def features_from_readings(readings: Readings) -> Features:
    """Mean dBm per AP and 1 dB counts per AP from a bind's readings; a BSSID repeated in
    one scan is averaged first (one reading per scan and AP).

    Plain Python: a bind has tens of readings, where array set-up costs more than the
    arithmetic.

    Parameters
    ----------
    readings : Readings

    Returns
    -------
    Features

    Examples
    --------
    >>> f = features_from_readings(Readings([1, 1, 2], ["a", "b", "a"], [-60, -70, -62], 2))
    >>> f.mean, f.counts["a"][1:]
    ({'a': -61.0, 'b': -70.0}, [1, 0, 1])
    """
    per: dict[tuple[int, str], list[float]] = {}
    for sid, ap, v in zip(readings.scan_ids, readings.bssids, readings.rssi, strict=True):
        e = per.get((sid, ap))
        if e is None:
            per[(sid, ap)] = [float(v), 1.0]
        else:
            e[0] += float(v)
            e[1] += 1.0
    by_ap: dict[str, list[float]] = {}
    for key in sorted(per, key=lambda k: k[0]):  # scans in id order (stable within)
        s, c = per[key]
        by_ap.setdefault(key[1], []).append(s / c)
    lo, top = GRID.lo, GRID.n_bins - 1
    mean: dict[str, float] = {}
    counts: dict[str, list[int]] = {}
    for ap in sorted(by_ap):
        vals = by_ap[ap]
        tot = 0.0
        for x in vals:
            tot += x
        mean[ap] = round(tot / len(vals), 3)
        bins = [min(max(round(x) - lo, 0), top) for x in vals]  # GRID.index (half to even)
        b0 = min(bins)
        row = [0] * (max(bins) - b0 + 1)
        for b in bins:
            row[b - b0] += 1
        counts[ap] = [b0, *row]
    return Features(n_scans=int(readings.n_scans), mean=mean, counts=counts)
