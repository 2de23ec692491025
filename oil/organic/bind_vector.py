"""A bind as a signal-strength vector (thesis §3.2.1).

A bind is the set of WiFi scans a user associated with one space. In signal space it is a
vector with one component per access point: the mean RSSI of that AP over the bind's scans,
and a fixed -100 dBm for APs the bind never heard (range, channel collision, missed scans).

Scans come either as a dense array (``n_scans x n_aps``, NaN where an AP was not heard) or
as mappings ``{ap_id: rssi}``; :class:`ApIndex` turns AP identifiers into stable columns so
all binds of a building live in one matrix.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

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

    Returns ``(group_ids, vectors)`` with one row per distinct group, in sorted order.
    Vectorised with ``np.add.at`` (no loop over binds).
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


@dataclass
class ApIndex:
    """Stable column numbers for access-point identifiers (e.g. BSSIDs), grown on demand."""

    columns: dict[str, int] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.columns)

    def add(self, aps: Iterable[str]) -> None:
        for ap in aps:
            if ap not in self.columns:
                self.columns[ap] = len(self.columns)

    def vector(
        self, scans: Sequence[Mapping[str, float]], unheard: float = UNHEARD_DBM
    ) -> np.ndarray:
        """The bind vector of scans given as ``{ap: rssi}`` mappings (unknown APs are added)."""
        for s in scans:
            self.add(s)
        dense = np.full((max(len(scans), 1), len(self.columns)), np.nan)
        for row, s in enumerate(scans):
            if s:
                cols = np.fromiter((self.columns[a] for a in s), dtype=int, count=len(s))
                dense[row, cols] = np.fromiter(s.values(), dtype=float, count=len(s))
        return bind_vector(dense, unheard)

    def pad(self, vectors: np.ndarray, unheard: float = UNHEARD_DBM) -> np.ndarray:
        """Widen vectors made when the index was smaller to the current number of columns."""
        vectors = np.atleast_2d(np.asarray(vectors, dtype=float))
        extra = len(self.columns) - vectors.shape[1]
        if extra <= 0:
            return vectors
        return np.hstack([vectors, np.full((vectors.shape[0], extra), unheard)])
