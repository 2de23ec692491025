"""Kullback-Leibler divergence of AP detection between devices (thesis §4.5.2).

AP ``i``'s presence at location ``l`` is a Bernoulli variable; for a test device S and a
training device T:

* Eq. 4.5: ``D_KL(J_i^S || J_i^T; l) = sum_{x in {0,1}} p^S(x|l) log(p^S(x|l) / p^T(x|l))``;
* Eq. 4.6: ``D_KL(S || T)`` = Eq. 4.5 summed over all APs and all locations.

Detection probabilities are m-estimate smoothed (Eq. 2.5) so that no probability is 0 and
the divergence stays finite.
"""

from __future__ import annotations

import numpy as np

from oil.fingerprint.estimators import detection_probability


def bernoulli_kl(p_s: np.ndarray | float, p_t: np.ndarray | float) -> np.ndarray:
    """Eq. 4.5 elementwise: KL divergence of Bernoulli(p_s) from Bernoulli(p_t), in nats.

    Parameters
    ----------
    p_s : ndarray or float
        Detection probabilities of the test device S.
    p_t : ndarray or float
        Those of the training device T (broadcast against ``p_s``; in (0, 1), as the
        m-estimate makes them, for a finite result).

    Returns
    -------
    ndarray
        The divergence per element (0 where the two agree).

    Examples
    --------
    >>> bernoulli_kl([0.5, 0.9], [0.5, 0.5]).round(4).tolist()
    [0.0, 0.3681]
    """
    ps = np.asarray(p_s, dtype=float)
    pt = np.asarray(p_t, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(ps > 0, ps * np.log(ps / pt), 0.0)
        b = np.where(ps < 1, (1 - ps) * np.log((1 - ps) / (1 - pt)), 0.0)
    return a + b


def detection_rates(
    rssi: np.ndarray,
    location: np.ndarray,
    n_locations: int,
    *,
    weight: float = 1.0,
    prior: float = 0.5,
) -> np.ndarray:
    """Smoothed p(J_i = 1 | l) per (location, AP) from scans (NaN = not detected).

    Parameters
    ----------
    rssi : ndarray, shape (n_scans, n_aps)
        Readings (dBm), NaN where the AP was not detected.
    location : ndarray of int, shape (n_scans,)
        Each scan's location index, in ``range(n_locations)``.
    n_locations : int
        Number of locations (rows of the result; one without scans gets the prior).
    weight : float, default=1.0
        The m-estimate's weight (Eq. 2.5).
    prior : float, default=0.5
        The m-estimate's prior detection probability.

    Returns
    -------
    ndarray, shape (n_locations, n_aps)
        ``(heard + weight * prior) / (scans + weight)``.

    Examples
    --------
    >>> rssi = np.array([[-60.0, np.nan], [-62.0, -80.0], [np.nan, -70.0]])
    >>> detection_rates(rssi, np.array([0, 0, 1]), 2).tolist()  # (heard + 0.5) / (n + 1)
    [[0.8333333333333334, 0.5], [0.25, 0.75]]
    """
    heard = ~np.isnan(np.asarray(rssi, dtype=float))
    loc = np.asarray(location, dtype=np.int64)
    det = np.zeros((n_locations, heard.shape[1]))
    np.add.at(det, loc, heard)
    n = np.bincount(loc, minlength=n_locations)[:, None]
    return detection_probability(det, n, weight=weight, prior=prior)


def device_divergence(
    p_s: np.ndarray, p_t: np.ndarray, *, locations: np.ndarray | None = None
) -> float:
    """Eq. 4.6: total detection divergence of test device S w.r.t. training device T.

    ``p_s``, ``p_t``: (n_locations, n_aps) detection probabilities; ``locations`` optionally
    restricts the sum to locations both devices measured.

    Parameters
    ----------
    p_s : ndarray, shape (n_locations, n_aps)
        Detection probabilities of the test device S (:func:`detection_rates`).
    p_t : ndarray, shape (n_locations, n_aps)
        Those of the training device T.
    locations : ndarray or None, default=None
        Indices (or a boolean mask) of the locations summed over (None: all).

    Returns
    -------
    float
        The divergence in nats (0 for identical devices).

    Examples
    --------
    >>> p = np.array([[0.5, 0.9], [0.2, 0.2]])
    >>> device_divergence(p, p), round(device_divergence(p, np.full((2, 2), 0.5)), 4)
    (0.0, 0.7536)
    """
    kl = bernoulli_kl(p_s, p_t)
    if locations is not None:
        kl = kl[np.asarray(locations)]
    return float(kl.sum())
