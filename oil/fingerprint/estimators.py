"""Class-conditional RSSI estimators per (space, access point), discretised to 1 dB bins.

Three estimators of p(s | space, AP), as the thesis defines them (§2.3.2, §4.2.1):

* ``hist``  — the categorical distribution (normalised histogram of the readings);
* ``gauss`` — a Gaussian with maximum-likelihood mean and variance, integrated over each bin;
* ``kde``   — a Parzen-window estimate with a Gaussian kernel of width ``b`` (Eq. 4.1),
  ``p(x) = 1/(n b) sum_i K((x - x_i) / b)``, evaluated on the bin grid.

Each is then regularised by the m-estimate of Eq. 2.5,
``p(x) = (N p_hat(x) + Phi p_bar(x)) / (N + Phi)`` with a uniform prior ``p_bar`` and
``Phi`` = the number of bins by default (the thesis used m = 70 bins for -94..-25 dBm; our
default grid covers -110..0 dBm, which holds what real phones report, Table 4.2).

Everything here is vectorised over a leading axis of (space, AP) pairs: ``counts`` is an
integer array of shape ``(n_pairs, n_bins)`` holding how many readings fell in each bin.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.special import ndtr

EstimatorKind = Literal["hist", "gauss", "kde"]
ESTIMATORS: tuple[str, ...] = ("hist", "gauss", "kde")


@dataclass(frozen=True)
class RSSIGrid:
    """The 1 dB bin grid: bins centred on the integers ``lo..hi`` dBm (inclusive).

    Readings outside the range are clipped into the end bins.

    Parameters
    ----------
    lo, hi : int, default -110 and 0
        The first and last bin centres, dBm.

    Examples
    --------
    >>> g = RSSIGrid(-100, -40)
    >>> g.n_bins, g.index([-120.0, -60.4, -30.0]).tolist()
    (61, [0, 40, 60])
    """

    lo: int = -110
    hi: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.lo, int) and isinstance(self.hi, int)) or self.hi <= self.lo:
            raise ValueError(f"RSSIGrid needs integers lo < hi, got lo={self.lo!r}, hi={self.hi!r}")

    @property
    def n_bins(self) -> int:
        """Number of bins, ``hi - lo + 1``."""
        return self.hi - self.lo + 1

    @property
    def centres(self) -> np.ndarray:
        """The bins' centres, dBm."""
        return np.arange(self.lo, self.hi + 1, dtype=float)

    def index(self, rssi: np.ndarray | float) -> np.ndarray:
        """Bin index of each reading (rounded to the nearest dB, clipped to the grid)."""
        r = np.rint(np.asarray(rssi, dtype=float)).astype(np.int64)
        return np.clip(r - self.lo, 0, self.n_bins - 1)


@dataclass(frozen=True)
class EstimatorConfig:
    """How a (space, AP) count row becomes a probability mass function.

    Parameters
    ----------
    kind : {"hist", "gauss", "kde"}, default="kde"
        Histogram, Gaussian ML, or Parzen window with a Gaussian kernel (Eq. 4.1).
    kernel_width : float, default=4.0
        KDE kernel width ``b`` in dB (Eq. 4.1); the thesis found 3-4 dB best across devices
        (Fig. 4-4). ``0`` makes ``kde`` identical to ``hist``.
    m_weight : float or None, default=None
        The m-estimate weight ``Phi`` of Eq. 2.5; ``None`` means the number of bins (thesis).
        ``0`` gives the unsmoothed (maximum-likelihood) estimate, ``inf`` the uniform prior.
    m_relative : float, default=0.0
        Beyond the thesis: add ``m_relative * N`` to ``Phi``, i.e. a prior weight that grows
        with the number of readings ``N``. With ``m_weight=0`` this is a fixed mixture
        ``(1 - e) p_hat + e p_bar`` with ``e = m_relative / (1 + m_relative)``, which no longer
        favours spaces with few readings (Eq. 2.5 with a constant ``Phi`` does: their pmfs
        stay close to uniform, so they win every AP the well-sampled spaces saw elsewhere).
    min_std : float, default=0.5
        Floor on the Gaussian's standard deviation in dB, so one reading is not a point mass
        narrower than the 1 dB quantisation.
    grid : RSSIGrid
        The bin grid (default -110..0 dBm).

    Examples
    --------
    >>> EstimatorConfig().phi  # Eq. 2.5's Phi defaults to the number of bins
    111.0
    >>> EstimatorConfig(kind="gauss", m_weight=0).phi
    0.0
    """

    kind: EstimatorKind = "kde"
    kernel_width: float = 4.0
    m_weight: float | None = None
    m_relative: float = 0.0
    min_std: float = 0.5
    grid: RSSIGrid = field(default_factory=RSSIGrid)

    def __post_init__(self) -> None:
        if self.kind not in ESTIMATORS:
            raise ValueError(f"unknown estimator {self.kind!r}; valid: {', '.join(ESTIMATORS)}")
        if self.kernel_width < 0:
            raise ValueError(f"kernel_width must be >= 0, got {self.kernel_width}")
        if self.m_weight is not None and self.m_weight < 0:
            raise ValueError(f"m_weight must be >= 0, got {self.m_weight}")
        if self.m_relative < 0:
            raise ValueError(f"m_relative must be >= 0, got {self.m_relative}")

    @property
    def phi(self) -> float:
        """The effective m-estimate weight (Eq. 2.5)."""
        return float(self.grid.n_bins if self.m_weight is None else self.m_weight)


def histogram_pmf(counts: np.ndarray) -> np.ndarray:
    """Normalised histogram of each row (rows with no readings give zeros).

    Parameters
    ----------
    counts : ndarray, shape (..., n_bins)

    Returns
    -------
    ndarray of float, same shape

    Examples
    --------
    >>> histogram_pmf(np.array([[1, 3, 0], [0, 0, 0]])).tolist()
    [[0.25, 0.75, 0.0], [0.0, 0.0, 0.0]]
    """
    c = np.asarray(counts, dtype=float)
    n = c.sum(axis=-1, keepdims=True)
    return np.divide(c, n, out=np.zeros_like(c), where=n > 0)


def gaussian_pmf(counts: np.ndarray, grid: RSSIGrid, *, min_std: float = 0.5) -> np.ndarray:
    """ML Gaussian of each row's readings, integrated over the 1 dB bins and renormalised.

    Parameters
    ----------
    counts : ndarray, shape (..., n_bins)
    grid : RSSIGrid
    min_std : float, default 0.5
        Floor of the fitted standard deviation, dB.

    Returns
    -------
    ndarray of float, same shape
        Zeros for rows with no readings.

    Examples
    --------
    >>> g = RSSIGrid(-5, 5)
    >>> p = gaussian_pmf(np.eye(11)[[4, 6]].sum(0), g)  # readings at -1 and +1 dBm
    >>> round(float(p.sum()), 6), int(np.argmax(p)) - 5, bool(p[4] == p[6])
    (1.0, 0, True)
    """
    c = np.asarray(counts, dtype=float)
    x = grid.centres
    n = c.sum(axis=-1, keepdims=True)
    safe_n = np.where(n > 0, n, 1.0)
    mu = (c @ x)[..., None] / safe_n
    var = (c @ (x**2))[..., None] / safe_n - mu**2
    sd = np.maximum(np.sqrt(np.maximum(var, 0.0)), min_std)
    edges = np.concatenate([x - 0.5, [x[-1] + 0.5]])
    cdf = ndtr((edges - mu) / sd)
    pmf = np.diff(cdf, axis=-1)
    tot = pmf.sum(axis=-1, keepdims=True)
    pmf = np.divide(pmf, tot, out=np.zeros_like(pmf), where=tot > 0)
    return np.where(n > 0, pmf, 0.0)


def kde_pmf(counts: np.ndarray, kernel_width: float) -> np.ndarray:
    """Parzen-window estimate (Eq. 4.1, Gaussian kernel of width ``b``) on the 1 dB grid.

    Readings are integer dBm, so the estimate is the histogram convolved with the
    discretised kernel; mass falling off the grid is renormalised back onto it.

    Parameters
    ----------
    counts : ndarray, shape (..., n_bins)
    kernel_width : float
        The kernel's standard deviation ``b``, dB; 0 or less gives the histogram.

    Returns
    -------
    ndarray of float, same shape

    Examples
    --------
    >>> p = kde_pmf(np.eye(21)[10], kernel_width=2.0)  # one reading in the middle bin
    >>> round(float(p.sum()), 6), int(np.argmax(p)), bool(p[8] == p[12] > 0)
    (1.0, 10, True)
    """
    if kernel_width <= 0:
        return histogram_pmf(counts)
    c = np.asarray(counts, dtype=float)
    nb = c.shape[-1]
    half = int(np.ceil(4 * kernel_width))
    offs = np.arange(-half, half + 1, dtype=float)
    kernel = np.exp(-0.5 * (offs / kernel_width) ** 2)
    kernel /= kernel.sum()
    # Convolution as a product with the banded (Toeplitz) kernel matrix: one BLAS call.
    d = np.arange(nb)[None, :] - np.arange(nb)[:, None]
    band = np.where(np.abs(d) <= half, kernel[np.clip(d + half, 0, 2 * half)], 0.0)
    return histogram_pmf(c @ band)


def m_estimate(
    pmf: np.ndarray,
    n: np.ndarray | float,
    phi: float,
    prior: np.ndarray | None = None,
    *,
    relative: float = 0.0,
) -> np.ndarray:
    """The m-estimate of Eq. 2.5: ``(N p_hat + Phi p_bar) / (N + Phi)``.

    ``prior`` defaults to the uniform distribution over the bins. ``phi = inf`` returns the
    prior; ``phi = 0`` returns ``pmf`` (where ``N > 0``). ``relative`` adds ``relative * N``
    to ``Phi`` (see :class:`EstimatorConfig`).

    Parameters
    ----------
    pmf : ndarray, shape (..., n_bins)
        The estimate ``p_hat``.
    n : ndarray or float
        Readings ``N`` behind each row.
    phi : float
        The weight ``Phi`` of the prior.
    prior : ndarray, shape (n_bins,), optional
    relative : float, default 0.0

    Returns
    -------
    ndarray of float, same shape as ``pmf``

    Examples
    --------
    >>> m_estimate(np.array([1.0, 0.0]), n=2, phi=2).tolist()  # (2 * p + 2 * 0.5) / 4
    [0.75, 0.25]
    """
    p = np.asarray(pmf, dtype=float)
    nb = p.shape[-1]
    bar = np.full(nb, 1.0 / nb) if prior is None else np.asarray(prior, dtype=float)
    n_arr = np.asarray(n, dtype=float)
    if n_arr.ndim == p.ndim - 1:
        n_arr = n_arr[..., None]
    if np.isinf(phi):
        return np.broadcast_to(bar, p.shape).copy()
    phi_n = phi + relative * n_arr
    denom = n_arr + phi_n
    safe = np.where(denom > 0, denom, 1.0)
    out = (n_arr * p + phi_n * bar) / safe
    return np.where(denom > 0, out, bar)


def estimate_pmf(counts: np.ndarray, config: EstimatorConfig) -> np.ndarray:
    """Regularised pmf of each count row under ``config`` (estimator + Eq. 2.5).

    Parameters
    ----------
    counts : ndarray, shape (..., n_bins)
        On ``config.grid``.
    config : EstimatorConfig

    Returns
    -------
    ndarray of float, same shape

    Examples
    --------
    >>> cfg = EstimatorConfig(kind="hist", m_weight=3.0, grid=RSSIGrid(-2, 0))
    >>> estimate_pmf(np.array([3, 0, 0]), cfg).round(4).tolist()  # (3 * [1, 0, 0] + 1) / 6
    [0.6667, 0.1667, 0.1667]
    """
    c = np.asarray(counts, dtype=float)
    if c.shape[-1] != config.grid.n_bins:
        raise ValueError(f"counts have {c.shape[-1]} bins, grid has {config.grid.n_bins}")
    if config.kind == "hist":
        raw = histogram_pmf(c)
    elif config.kind == "gauss":
        raw = gaussian_pmf(c, config.grid, min_std=config.min_std)
    else:
        raw = kde_pmf(c, config.kernel_width)
    return m_estimate(raw, c.sum(axis=-1), config.phi, relative=config.m_relative)


def log_pmf(counts: np.ndarray, config: EstimatorConfig) -> np.ndarray:
    """``log`` of :func:`estimate_pmf` as float32 (the localizer's look-up table).

    Parameters
    ----------
    counts : ndarray, shape (..., n_bins)
    config : EstimatorConfig

    Returns
    -------
    ndarray of float32, same shape
        ``-inf`` where the probability is 0.

    Examples
    --------
    >>> cfg = EstimatorConfig(kind="hist", m_weight=0.0, grid=RSSIGrid(-1, 0))
    >>> t = log_pmf(np.array([1, 1]), cfg)
    >>> t.dtype.name, np.exp(t).tolist()
    ('float32', [0.5, 0.5])
    """
    with np.errstate(divide="ignore"):
        return np.log(estimate_pmf(counts, config)).astype(np.float32)


def detection_probability(
    n_detected: np.ndarray, n_scans: np.ndarray, *, weight: float = 1.0, prior: float = 0.5
) -> np.ndarray:
    """Per-(space, AP) detection probability p(J=1 | l) for Eqs. 4.2-4.3, m-estimate smoothed.

    ``(n_detected + weight * prior) / (n_scans + weight)`` — Eq. 2.5 applied to the
    two-outcome (Bernoulli) distribution, so no probability is exactly 0 or 1.

    Parameters
    ----------
    n_detected, n_scans : ndarray
        Scans that heard the AP, and all scans, per pair.
    weight : float, default 1.0
    prior : float, default 0.5

    Returns
    -------
    ndarray of float

    Examples
    --------
    >>> detection_probability(np.array([0, 3]), np.array([3, 3])).tolist()
    [0.125, 0.875]
    """
    d = np.asarray(n_detected, dtype=float)
    n = np.asarray(n_scans, dtype=float)
    return (d + weight * prior) / (n + weight)
