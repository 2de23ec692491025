"""A log-distance path-loss model per access point, fitted to cell fingerprints.

The cell fingerprints (:mod:`oil.fingerprint.cells`) are kernel means of the survey's scans;
a cell the survey barely reaches used to be shrunk towards the floor's mean scan, the same
for every such cell, so that far from the survey the WiFi said nothing. A physical model
says more: the log-distance path-loss model (thesis §2.2.2, Eq. 2.1: ``P = P_0 - 10 gamma
log10(d / d_0) + eps``) with a fitted source position, level and slope per AP predicts each
AP's mean scan wherever the survey did not go. The cells then shrink towards that
prediction instead (``fit_cell_fingerprints(prior="path_loss")``). The thesis's objection
to propagation models (walls and furniture break Eq. 2.1) holds near the survey, which is
why the kernel means keep the say there: the model is only the prior.

The fit is to the surveyed cells' local means (values ``rssi + 100``, 0 = not heard, so a
mean already counts how often the AP was missed; the cells that never heard the AP count,
with their 0), thinned to one cell per ``grid`` square:
for each AP, weighted least squares of ``v = a + b log10(d + 1)`` (Eq. 2.1, ``d_0`` 1 m)
over the cells hearing it, ``d`` the distance to a candidate source, the source searched
on a coarse lattice around the strongest cell and then refined; ``a``, ``b`` in closed
form per candidate. Walls
and floors are not modelled (a wall is the kernel means' job near the survey). Parameters
are rounded as the wire form sends them, so a device recomputes the served prior exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

#: the slope's bounds (value units per decade of distance; 10 n for a path-loss exponent n)
SLOPE_RANGE = (-60.0, -5.0)


@dataclass(frozen=True, eq=False)
class PathLossPrior:
    """Per AP: the source position, the level ``intercept`` at 0 m and the ``slope`` per
    decade of distance (+1 m), and whether it was fitted (``fitted``; the others keep the
    floor's mean).

    Parameters
    ----------
    source : numpy.ndarray
        (A, 2) each AP's fitted source position (m).
    intercept, slope : numpy.ndarray
        (A,) the model ``max(intercept + slope * log10(d + 1), 0)`` of the mean
        ``rssi + 100`` at distance ``d`` (m).
    fitted : numpy.ndarray
        (A,) bool, the APs heard at enough cells to fit.

    Examples
    --------
    >>> import numpy as np
    >>> pl = PathLossPrior(np.array([[0.0, 0.0]]), np.array([60.0]), np.array([-30.0]),
    ...                    np.array([True]))
    >>> pl.predict(np.array([[0.0, 0.0], [9.0, 0.0]]), np.array([5.0])).ravel().tolist()
    [60.0, 30.0]
    """

    source: np.ndarray  # (A, 2) m
    intercept: np.ndarray  # (A,)
    slope: np.ndarray  # (A,)
    fitted: np.ndarray  # (A,) bool

    def predict(self, xy: np.ndarray, fallback: np.ndarray) -> np.ndarray:
        """(N, A) each AP's predicted mean at ``xy`` (clipped at 0), ``fallback`` (A,) for
        the APs not fitted."""
        xy = np.asarray(xy, float)
        d = np.sqrt(((xy[:, None, :] - self.source[None, :, :]) ** 2).sum(axis=2))
        v = np.maximum(self.intercept[None, :] + self.slope[None, :] * np.log10(d + 1.0), 0.0)
        return np.where(self.fitted[None, :], v, np.asarray(fallback, float)[None, :])

    def to_wire(self) -> dict[str, Any]:
        """The JSON form (the fitted APs' parameters; the rest are not sent)."""
        i = np.flatnonzero(self.fitted)
        return {
            "aps": i.tolist(),
            "source_xy": self.source[i].tolist(),
            "intercept": self.intercept[i].tolist(),
            "slope": self.slope[i].tolist(),
        }

    @classmethod
    def from_wire(cls, doc: dict[str, Any], n_aps: int) -> PathLossPrior:
        """Back from :meth:`to_wire` over ``n_aps`` access points."""
        i = np.asarray(doc["aps"], np.int64)
        if len(i) and (i.min() < 0 or i.max() >= n_aps):
            raise ValueError("path_loss.aps: an index outside ap_ids")
        src, icpt, slope = np.zeros((n_aps, 2)), np.zeros(n_aps), np.zeros(n_aps)
        fitted = np.zeros(n_aps, bool)
        src[i] = np.asarray(doc["source_xy"], float).reshape(len(i), 2)
        icpt[i], slope[i], fitted[i] = doc["intercept"], doc["slope"], True
        return cls(src, icpt, slope, fitted)


def fit_path_loss(
    xy: np.ndarray,
    local: np.ndarray,
    weight: np.ndarray,
    *,
    min_weight: float = 0.3,
    grid: float = 2.0,
    radius: float = 20.0,
    min_cells: int = 6,
    chunk: int = 8,
) -> PathLossPrior:
    """Fit one log-distance model per AP to the cells' local kernel means.

    Parameters
    ----------
    xy : numpy.ndarray
        (N, 2) the cells' positions (m).
    local : numpy.ndarray
        (N, A) each cell's local kernel mean (0 where no scan is near).
    weight : numpy.ndarray
        (N,) each cell's support (sum of kernel weights).
    min_weight : float, default=0.3
        Cells with less support are not observations.
    grid : float, default=2.0
        One observation cell per ``grid`` square (neighbouring kernel means are alike).
    radius : float, default=20.0
        The source is searched within ``radius`` of the AP's strongest cell (4 m lattice,
        then a 5 x 5 lattice of 1 m around the best), fitted to the observation cells
        within ``2 * radius`` of it (hearing it or not).
    min_cells : int, default=6
        An AP heard at fewer observation cells is not fitted.
    chunk : int, default=8
        APs fitted together (memory ~ chunk x cells hearing an AP x candidates).

    Returns
    -------
    PathLossPrior

    Examples
    --------
    >>> import numpy as np
    >>> g = np.stack(np.meshgrid(np.arange(0, 30.0, 2), np.arange(0, 10.0, 2)), -1).reshape(-1, 2)
    >>> v = np.maximum(70 - 25 * np.log10(np.linalg.norm(g - [12, 4], axis=1) + 1), 0)[:, None]
    >>> pl = fit_path_loss(g, v, np.ones(len(g)))
    >>> pl.source[0].tolist(), round(float(pl.intercept[0])), round(float(pl.slope[0]))
    ([12.0, 4.0], 70, -25)
    """
    xy, local, weight = np.asarray(xy, float), np.asarray(local, float), np.asarray(weight, float)
    n_aps = local.shape[1]
    _, first = np.unique(np.round(xy / grid), axis=0, return_index=True)
    obs = np.sort(first[weight[first] > min_weight])
    o_xy, o_v, o_w = xy[obs], local[obs], weight[obs]
    src, icpt = np.zeros((n_aps, 2)), np.zeros(n_aps)
    slope, fitted = np.zeros(n_aps), np.zeros(n_aps, bool)
    heard = o_v > 0
    count = heard.sum(axis=0)
    aps = np.flatnonzero(count >= min_cells)
    if len(aps) == 0:
        return PathLossPrior(src, icpt, slope, fitted)
    peak = o_xy[np.argmax(np.where(heard, o_v, -1.0), axis=0)]  # (A, 2)
    # every observation cell near the peak, those not hearing the AP too (a mean of 0 there:
    # without them nothing holds the model down where the AP is out of range)
    use = ((o_xy[:, None, :] - peak[None, :, :]) ** 2).sum(axis=2) < (2 * radius) ** 2  # (R, A)
    coarse = _lattice(radius, 4.0)
    fine = _lattice(2.0, 1.0, square=True)
    aps = aps[np.argsort(use[:, aps].sum(axis=0), kind="stable")]  # similar sizes together
    for lo in range(0, len(aps), chunk):
        a = aps[lo : lo + chunk]
        rows, w = _padded(use[:, a], o_w)
        p, v = o_xy[rows], o_v[rows, a[:, None]]  # (C, R, 2), (C, R)
        best, _, _ = _best_source(p, v, w, peak[a][:, None, :] + coarse[None])
        s, b0, b1 = _best_source(p, v, w, best[:, None, :] + fine[None])
        src[a], icpt[a], slope[a] = s, b0, b1
    fitted[aps] = True
    return PathLossPrior(np.round(src, 2), np.round(icpt, 3), np.round(slope, 3), fitted)


def _lattice(radius: float, step: float, square: bool = False) -> np.ndarray:
    """(K, 2) the offsets of a square lattice of ``step`` within ``radius`` of 0 (with
    ``square``: within the square of half-side ``radius``)."""
    r = np.arange(-radius, radius + 1e-9, step)
    off = np.stack(np.meshgrid(r, r), axis=-1).reshape(-1, 2)
    return off if square else off[(off**2).sum(axis=1) <= radius**2 + 1e-9]


def _padded(use: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per AP (columns of ``use``, R x C) the indices of its observation rows, padded to
    the longest with weight 0: (C, L) rows and (C, L) weights."""
    n = use.sum(axis=0)
    length = int(n.max())
    order = np.argsort(~use, axis=0, kind="stable")[:length].T  # the used rows first
    valid = np.arange(length)[None, :] < n[:, None]
    return order, np.where(valid, w[order], 0.0)


def _best_source(
    p: np.ndarray, v: np.ndarray, w: np.ndarray, cand: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per AP the candidate source (of ``cand``, C x K x 2) whose weighted least-squares
    fit ``v ~ a + b log10(d + 1)`` (b clipped to :data:`SLOPE_RANGE`) leaves the least
    squared error; (C, 2) sources, (C,) ``a`` and ``b``."""
    d = np.sqrt(((p[:, :, None, :] - cand[:, None, :, :]) ** 2).sum(axis=3))  # (C, R, K)
    g = np.log10(d + 1.0)
    ww = w[:, :, None]
    sw = w.sum(axis=1)[:, None]  # (C, 1)
    gm = (ww * g).sum(axis=1) / sw  # (C, K)
    vm = (w * v).sum(axis=1)[:, None] / sw  # (C, 1)
    gc = g - gm[:, None, :]
    cov = (ww * gc * (v - vm)[:, :, None]).sum(axis=1)
    var = (ww * gc**2).sum(axis=1)
    b = np.clip(cov / np.maximum(var, 1e-12), *SLOPE_RANGE)
    a = vm - b * gm
    sse = (ww * (v[:, :, None] - a[:, None, :] - b[:, None, :] * g) ** 2).sum(axis=1)
    k = np.argmin(sse, axis=1)
    i = np.arange(len(k))
    return cand[i, k], a[i, k], b[i, k]
