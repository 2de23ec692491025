"""Tuning the clustering cut-off d* (thesis §3.2.2, Eqs. 3.5-3.6).

From labelled binds, estimate P(d | H0: same location) and P(d | H1: different
locations) of the Eq. 3.2 distance; d* is where the posteriors cross,
P(d|H0) P(H0) = P(d|H1) P(H1), searched upwards from the mode of P(d|H0).
Two priors, as in the thesis: equal (P(H0) = 1/2) and "90 % of binds correct"
(P(H0) = 0.9^2).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.stats import gaussian_kde

from oil.organic.signal_distance import pairwise_signal_distance

PRIOR_EQUAL = 0.5
PRIOR_90PCT = 0.9**2  # §3.2.2: P(H0) ~ 0.9^2 when 90 % of binds are correct


def labelled_pair_distances(
    vectors: np.ndarray,
    labels: np.ndarray,
    groups: np.ndarray | None = None,
    max_pairs: int = 200_000,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 3.2 distances of same-label pairs and of different-label pairs.

    Parameters
    ----------
    vectors : ndarray, shape (n, n_aps)
        Bind vectors (§3.2.1).
    labels : ndarray, shape (n,)
        Their true spaces.
    groups : ndarray, shape (n,), optional
        E.g. the building: different-label pairs only within a group.
    max_pairs : int, default 200000
        At most this many different-label pairs are kept (random subset).
    seed : int, default 0

    Returns
    -------
    d_same, d_diff : ndarray
        Distances of the same-label and of the different-label pairs.

    Examples
    --------
    >>> v = np.array([[-50, -80], [-52, -78], [-85, -45], [-83, -47.0]])
    >>> d_same, d_diff = labelled_pair_distances(v, np.array(["k", "k", "h", "h"]))
    >>> d_same.tolist(), d_diff.tolist()
    ([2.0, 2.0], [35.0, 33.0, 33.0, 31.0])
    """
    labels = np.asarray(labels)
    d = pairwise_signal_distance(vectors)
    iu = np.triu_indices(len(labels), k=1)
    dd = d[iu]
    same = labels[iu[0]] == labels[iu[1]]
    diff = ~same
    if groups is not None:
        g = np.asarray(groups)
        diff &= g[iu[0]] == g[iu[1]]
    d_diff = dd[diff]
    if len(d_diff) > max_pairs:
        d_diff = np.random.default_rng(seed).choice(d_diff, max_pairs, replace=False)
    return dd[same], d_diff


class ThresholdTuner:
    """Estimate the two class-conditional densities and find d*.

    Parameters
    ----------
    method : {"kde", "hist"}, default="kde"
    bin_width : float, default=0.5
        Grid step in dB (and histogram bin width).
    bandwidth : float or None, default=None
        KDE bandwidth factor (scipy's ``bw_method``); None = Scott's rule.

    Examples
    --------
    Same-space pairs about 6 dB apart, different-space pairs about 20 dB:

    >>> rng = np.random.default_rng(0)
    >>> tuner = ThresholdTuner().fit(rng.normal(6, 2, 500).clip(0), rng.normal(20, 4, 500))
    >>> round(tuner.d_star(), 1), round(tuner.d_star(PRIOR_90PCT), 1)
    (11.1, 12.0)
    """

    def __init__(
        self, method: str = "kde", bin_width: float = 0.5, bandwidth: float | None = None
    ) -> None:
        self.method = method
        self.bin_width = bin_width
        self.bandwidth = bandwidth

    def fit(self, d_same: np.ndarray, d_diff: np.ndarray) -> ThresholdTuner:
        """Estimate P(d | H0) and P(d | H1) from same- and different-space distances."""
        if self.method not in ("kde", "hist"):
            raise ValueError("method must be 'kde' or 'hist'")
        d_same, d_diff = np.asarray(d_same, float), np.asarray(d_diff, float)
        if len(d_same) < 2 or len(d_diff) < 2:
            raise ValueError("need at least two distances of each kind")
        hi = float(max(d_same.max(), d_diff.max())) + 5 * self.bin_width
        self.grid_ = np.arange(0.0, hi, self.bin_width)
        if self.method == "kde":
            self.p_same_ = gaussian_kde(d_same, self.bandwidth)(self.grid_)
            self.p_diff_ = gaussian_kde(d_diff, self.bandwidth)(self.grid_)
        else:
            edges = np.append(self.grid_, hi + self.bin_width) - self.bin_width / 2
            self.p_same_ = np.histogram(d_same, edges, density=True)[0]
            self.p_diff_ = np.histogram(d_diff, edges, density=True)[0]
        self.n_same_, self.n_diff_ = len(d_same), len(d_diff)
        return self

    def d_star(self, prior_same: float = PRIOR_EQUAL) -> float:
        """Eq. 3.6: the first d above the mode of P(d|H0) where H1's posterior wins."""
        if not hasattr(self, "grid_"):
            raise RuntimeError("ThresholdTuner is not fitted")
        a = self.p_same_ * prior_same
        b = self.p_diff_ * (1.0 - prior_same)
        start = int(np.argmax(self.p_same_))
        above = np.flatnonzero(b[start:] > a[start:])
        if len(above) == 0:
            return float(self.grid_[-1])
        j = start + int(above[0])
        if j == 0:
            return float(self.grid_[0])
        # linear interpolation of the crossing between grid points j-1 and j
        f0, f1 = a[j - 1] - b[j - 1], a[j] - b[j]
        t = f0 / (f0 - f1) if f0 != f1 else 0.0
        return float(self.grid_[j - 1] + t * self.bin_width)

    def report(self) -> dict[str, Any]:
        """d* at equal priors and at 90 % correct binds beside the thesis's (JSON-ready)."""
        return {
            "method": self.method,
            "n_same_pairs": int(self.n_same_),
            "n_different_pairs": int(self.n_diff_),
            "d_star_equal_priors": self.d_star(PRIOR_EQUAL),
            "d_star_90pct_correct": self.d_star(PRIOR_90PCT),
            "thesis": {"d_star_equal_priors": 12.0, "d_star_90pct_correct": 15.0},
        }
