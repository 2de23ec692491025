"""WiFi as an emission factor on route-network cell states (WiFi fusion, issue 13 §3).

The thesis leaves radio out of the matcher (future work, §8.5). Here a scan observed at
time t adds ``log p(scan | cell)`` to the emission of every cell state, from the per-cell
fingerprints of :mod:`oil.fingerprint.cells`. With ``D_c = ||x - mu_c||^2``:

    log p(x | c) = log(eps + (1 - eps) exp(-beta (D_c - min_c D_c)))     (up to a constant)

an isotropic Gaussian in dB with an outlier floor ``eps`` (a scan that matches nowhere well
must not veto the motion), where ``x = max(rssi + 100, 0)`` over the floor's APs (0 = not
heard, so a missing strong AP costs as much as a wrong reading). APs the floor's
fingerprints do not know add ``x_a^2`` to every cell alike: nothing for the position, but
it counts against the floor when floors are compared (:func:`floor_scores`). ``beta`` and
``eps`` are learned from held-out survey walks (:meth:`CellWiFiModel.fit_beta`) by
maximising the posterior mass near the true positions: per-AP readings are far from
independent, and their nominal variance would make the HMM trust each scan too much.

Optionally (``kappa > 0``) the emission knows how well each cell is surveyed: a cell's mean
is an estimate from a kernel weight ``w_c`` of scans (plus the m-estimate's ``m`` towards
the floor's mean), so a scan's predictive variance there is the noise times
``v_c = 1 + kappa / (w_c + m)`` (the Gaussian predictive of a mean estimated from ``w_c + m``
samples: ``kappa = 1`` nominally), and

    log p(x | c) = -beta D_c / v_c - alpha log v_c

with ``alpha`` the (tempered) half-dimension of the Gaussian's normaliser: a sparsely
surveyed cell gets a wider, flatter likelihood, neither sharp at a shrunk mean nor vetoed.
``kappa`` and ``alpha`` are fitted with ``beta`` on held-out survey walks.

Everything is a matrix product over (scans x APs) x (APs x cells): no loop over cells.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from oil.fingerprint.cells import RSSI_FLOOR, CellFingerprints

#: A dB-scale sigma of about 10 dB per AP; refit with :meth:`CellWiFiModel.fit_beta`.
DEFAULT_BETA = 1.0 / (2 * 10.0**2)


@dataclass(frozen=True, eq=False)
class ScanBatch:
    """Scans as vectors over one floor's APs plus the energy of the APs it does not know.

    Made by :meth:`CellWiFiModel.batch`.

    Parameters
    ----------
    x : sparse (S, A)
        ``max(rssi + 100, 0)`` of each scan over the floor's APs (0: not heard).
    foreign : array (S,)
        The sum of ``x^2`` over the APs of each scan the floor does not know.

    Examples
    --------
    >>> from scipy import sparse
    >>> b = ScanBatch(sparse.csr_matrix(np.array([[58.0, 12.0]])), np.array([2500.0]))
    >>> b.x.shape, b.foreign.tolist()
    ((1, 2), [2500.0])
    """

    x: sparse.csr_matrix  # (S, A)
    foreign: np.ndarray  # (S,) sum of x^2 over unknown APs
    #: (S, A) 1 where a known AP's reading is left out of the scan (already counted in an
    #: earlier scan): that AP counts neither as heard nor as not heard; None: no such AP
    masked: sparse.csr_matrix | None = None


class CellWiFiModel:
    """WiFi emission over cells.

    Parameters
    ----------
    fingerprints : CellFingerprints
        The floor's per-cell mean scan vectors.
    beta : float, default=DEFAULT_BETA
        Inverse temperature of the Gaussian (1 / 2 sigma^2, per dB^2).
    eps : float, default=1e-4
        The outlier floor of the emission, in [0, 1).
    kappa : float, default=0.0
        The survey-support variance factor: a cell's variance is ``1 + kappa / (w_c + m)``
        times the noise (0: every cell alike, the plain emission).
    alpha : float, default=0.0
        The weight of ``log v_c`` (the Gaussian normaliser's tempered half-dimension).

    Examples
    --------
    Two cells 10 m apart, each near one of two APs; the first scan is heard near cell 0,
    the second near cell 1 with an AP this floor does not know:

    >>> from oil.fingerprint.cells import CellFingerprints
    >>> fp = CellFingerprints("F1", ("a", "b"), np.array([[0.0, 0.0], [10.0, 0.0]]),
    ...                       np.array([[60.0, 10.0], [10.0, 60.0]]), np.ones(2), 2.0)
    >>> m = CellWiFiModel(fp, beta=0.01)
    >>> batch = m.batch([(["a", "b"], np.array([-42.0, -88.0])),
    ...                  (["b", "zz"], np.array([-45.0, -50.0]))])
    >>> batch.x.toarray().tolist(), batch.foreign.tolist()
    ([[58.0, 12.0], [0.0, 55.0]], [0.0, 2500.0])
    >>> m.log_emission(batch).round(2).tolist()
    [[0.0, -9.21], [-9.21, 0.0]]

    With the support variance, a barely surveyed cell (weight 0.1) is flatter (-8.08
    against -9.21 for the first scan there):

    >>> fq = CellFingerprints("F1", ("a", "b"), fp.xy, fp.mu, np.array([4.0, 0.1]), 2.0)
    >>> CellWiFiModel(fq, beta=0.01, kappa=1.0, alpha=2.0).log_emission(batch).round(2).tolist()
    [[0.0, -8.08], [-9.21, 0.0]]
    """

    def __init__(
        self,
        fingerprints: CellFingerprints,
        beta: float = DEFAULT_BETA,
        eps: float = 1e-4,
        *,
        kappa: float = 0.0,
        alpha: float = 0.0,
    ) -> None:
        if beta <= 0 or not 0 <= eps < 1 or kappa < 0 or alpha < 0:
            raise ValueError("beta must be > 0, eps in [0, 1), kappa and alpha >= 0")
        self.fingerprints = fingerprints
        self.beta = beta
        self.eps = eps
        self.kappa = kappa
        self.alpha = alpha
        self.point_beta = 10 * beta
        self.index_ = {b: j for j, b in enumerate(fingerprints.ap_ids)}
        self.mu_ = np.ascontiguousarray(fingerprints.mu, dtype=np.float32)
        self.mu_t_ = np.ascontiguousarray(self.mu_.T)  # (A, N) for sparse @ dense
        self.mu_sq_ = (self.mu_.astype(np.float64) ** 2).sum(axis=1)
        self._mu_sq_t: np.ndarray | None = None  # (A, N) mu^2, made when first needed

    @property
    def n_cells(self) -> int:
        return len(self.mu_)

    def support_variance(self, kappa: float | None = None) -> np.ndarray:
        """(N,) each cell's variance factor ``v_c = 1 + kappa / (w_c + m)`` (``kappa``:
        this model's unless given)."""
        k = self.kappa if kappa is None else kappa
        fp = self.fingerprints
        return 1.0 + k / np.maximum(np.asarray(fp.weight, float) + fp.prior_weight, 1e-3)

    def batch(
        self,
        scans: Sequence[tuple[Sequence[str], np.ndarray]],
        *,
        exclude: Sequence[np.ndarray] | None = None,
    ) -> ScanBatch:
        """Vectorise scans ``(bssids, rssi)`` over this floor's APs; ``exclude`` (one boolean
        mask per scan over its readings) leaves readings out of the distance altogether
        (neither heard nor missing: a phone's cached reading already entered with an
        earlier scan)."""
        rows, cols, vals, foreign = [], [], [], np.zeros(len(scans))
        m_rows, m_cols = [], []
        for i, (bssids, rssi) in enumerate(scans):
            v = np.maximum(np.asarray(rssi, float) - RSSI_FLOOR, 0.0)
            idx = np.array([self.index_.get(b, -1) for b in bssids], dtype=np.int64)
            if exclude is not None:
                ex = np.asarray(exclude[i], bool)
                m_cols.append(np.unique(idx[ex & (idx >= 0)]))
                m_rows.append(np.full(len(m_cols[-1]), i))
                v, idx = v[~ex], idx[~ex]
            ok = idx >= 0
            # one value per AP (the strongest if a BSSID repeats)
            order = np.argsort(idx[ok], kind="stable")
            u, first = np.unique(idx[ok][order], return_index=True)
            vv = np.maximum.reduceat(v[ok][order], first) if len(u) else np.empty(0)
            rows.append(np.full(len(u), i))
            cols.append(u)
            vals.append(vv)
            foreign[i] = float((v[~ok] ** 2).sum())
        r = np.concatenate(rows) if rows else np.empty(0, int)
        c = np.concatenate(cols) if cols else np.empty(0, int)
        d = np.concatenate(vals) if vals else np.empty(0)
        x = sparse.csr_matrix((d, (r, c)), shape=(len(scans), self.mu_.shape[1]))
        masked = None
        if m_rows and sum(len(m) for m in m_rows):
            mr, mc = np.concatenate(m_rows), np.concatenate(m_cols)
            masked = sparse.csr_matrix(
                (np.ones(len(mr), np.float32), (mr, mc)), shape=x.shape, dtype=np.float32
            )
        return ScanBatch(x, foreign, masked)

    def sq_distance(self, batch: ScanBatch) -> np.ndarray:
        """(S, N) squared distance ``||x - mu_c||^2`` including the unknown APs' energy."""
        x = batch.x
        x_sq = np.asarray(x.multiply(x).sum(axis=1)).ravel() + batch.foreign
        cross = np.asarray(x.astype(np.float32) @ self.mu_t_, dtype=np.float64)
        d = x_sq[:, None] - 2.0 * cross + self.mu_sq_[None, :]
        if batch.masked is not None:  # the left-out APs' mu^2 terms
            if self._mu_sq_t is None:
                self._mu_sq_t = self.mu_t_ * self.mu_t_
            d -= np.asarray(batch.masked @ self._mu_sq_t, dtype=np.float64)
        return np.maximum(d, 0.0)

    def log_emission(self, batch: ScanBatch) -> np.ndarray:
        """(S, N) robust log p(scan | cell), up to a per-scan constant:
        ``log(eps + (1 - eps) exp(-beta (D_c - min D)))``."""
        return self.emission(self.sq_distance(batch))

    def emission(self, d: np.ndarray) -> np.ndarray:
        """:meth:`log_emission` from precomputed squared distances ``d`` (S, N)."""
        if self.kappa > 0:
            v = self.support_variance()
            return _robust_z(-self.beta * d / v - self.alpha * np.log(v), self.eps)
        return _robust(d, self.beta, self.eps)

    def fit_beta(
        self,
        batch: ScanBatch,
        true_xy: np.ndarray,
        radius: float = 3.0,
        betas: np.ndarray | None = None,
        epss: np.ndarray | None = None,
        max_scans: int = 300,
        *,
        kappas: Sequence[float] = (),
        alphas: Sequence[float] = (0.0,),
    ) -> tuple[float, float]:
        """The (beta, eps) maximising the mean log posterior mass of the cells within
        ``radius`` m of the true positions of held-out scans (their fingerprints must not
        include them); sets and returns them. At most ``max_scans`` scans (evenly spaced)
        are scored. With ``kappas``, the support variance's ``kappa`` and ``alpha`` (of
        ``alphas``) are fitted too, with ``beta`` and at the plain fit's ``eps``, and kept
        if they score better than the plain emission (``kappa = 0``)."""
        batch, true_xy = _subsample(batch, true_xy, max_scans)
        d = self.sq_distance(batch)
        near = cKDTree(self.fingerprints.xy).query_ball_point(true_xy, radius)
        rows = np.repeat(np.arange(len(d)), [len(n) for n in near])
        cols = np.concatenate([np.asarray(n, dtype=np.int64) for n in near])
        mask = np.zeros(d.shape, bool)
        mask[rows, cols] = True
        ok = mask.any(axis=1)
        d, mask = d[ok], mask[ok]
        betas = np.geomspace(1e-4, 1e-1, 13) if betas is None else betas
        epss = np.array([1e-6, 1e-4, 1e-3, 1e-2]) if epss is None else epss
        delta = d - d.min(axis=1, keepdims=True)
        best, arg = -np.inf, (self.beta, self.eps, 0.0, 0.0)
        for b in betas:
            for e, score in zip(epss, _mass_scores(-float(b) * delta, mask, epss), strict=True):
                if score > best:
                    best, arg = score, (float(b), float(e), 0.0, 0.0)
        e0 = np.array([arg[1]])
        for k in kappas:
            v = self.support_variance(float(k))
            for a in alphas:
                for b in betas:
                    score = _mass_scores(-float(b) * d / v - float(a) * np.log(v), mask, e0)[0]
                    if score > best:
                        best, arg = score, (float(b), arg[1], float(k), float(a))
        self.beta, self.eps, self.kappa, self.alpha = arg
        return arg[0], arg[1]

    def fit_point_beta(
        self,
        batch: ScanBatch,
        true_xy: np.ndarray,
        betas: np.ndarray | None = None,
        max_scans: int = 300,
    ) -> float:
        """The beta whose posterior-mean position (the WiFi-only estimate) has the least
        mean error on held-out scans (at most ``max_scans``, evenly spaced); sets
        ``point_beta`` and returns it."""
        batch, true_xy = _subsample(batch, true_xy, max_scans)
        d = self.sq_distance(batch)
        betas = np.geomspace(1e-4, 1e-1, 13) if betas is None else betas
        errs = [
            float(
                np.mean(
                    np.linalg.norm(
                        posterior_positions(-b * d, self.fingerprints.xy) - true_xy, axis=1
                    )
                )
            )
            for b in betas
        ]
        self.point_beta = float(betas[int(np.argmin(errs))])
        return self.point_beta

    def positions(self, d: np.ndarray) -> np.ndarray:
        """(S, 2) WiFi-only position of each scan from its squared distances ``d``."""
        return posterior_positions(-self.point_beta * d, self.fingerprints.xy)


def _subsample(
    batch: ScanBatch, true_xy: np.ndarray, max_scans: int
) -> tuple[ScanBatch, np.ndarray]:
    if batch.x.shape[0] <= max_scans:
        return batch, true_xy
    pick = np.linspace(0, batch.x.shape[0] - 1, max_scans).astype(int)
    return ScanBatch(batch.x[pick], batch.foreign[pick]), true_xy[pick]


def _robust(d: np.ndarray, beta: float, eps: float) -> np.ndarray:
    z = -beta * (d - d.min(axis=1, keepdims=True))
    return np.logaddexp(np.log(eps), np.log1p(-eps) + z) if eps > 0 else z


def _mass_scores(z: np.ndarray, mask: np.ndarray, epss: np.ndarray) -> list[float]:
    """Per outlier floor ``eps``, the mean log posterior mass of the ``mask`` cells under
    the robust emission of the log-likelihoods ``z`` (S, N)."""
    g = np.exp(z - z.max(axis=1, keepdims=True))  # the Gaussian part, 1 at the best cell
    g_all, g_near = g.sum(axis=1), np.where(mask, g, 0.0).sum(axis=1)
    n_near, n = mask.sum(axis=1), z.shape[1]
    # sum_c eps + (1 - eps) g_c, over the near cells and over all cells
    return [
        float(np.mean(np.log(n_near * e + (1 - e) * g_near) - np.log(n * e + (1 - e) * g_all)))
        for e in epss
    ]


def _robust_z(z: np.ndarray, eps: float) -> np.ndarray:
    """The outlier floor on log-likelihoods ``z`` (S, N), relative to each row's best."""
    z = z - z.max(axis=1, keepdims=True)
    return np.logaddexp(np.log(eps), np.log1p(-eps) + z) if eps > 0 else z


def floor_scores(
    models: Sequence[CellWiFiModel],
    scans: Sequence[tuple[Sequence[str], np.ndarray]],
    distances: list[np.ndarray] | None = None,
    *,
    exclude: Sequence[np.ndarray] | None = None,
) -> np.ndarray:
    """(n_floors,) mean over the scans of the best cell's squared distance on each floor
    (lower is better); comparable across floors because unknown APs count as not heard.
    ``distances``, if given, receives each floor's (S, N) squared distances.

    Parameters
    ----------
    models : sequence of CellWiFiModel
        One model per floor.
    scans : sequence of (bssids, rssi)
        The scans, each its BSSIDs and their RSSI (dBm).
    distances : list, optional
        Appended with each floor's squared distances, in the order of ``models``.
    exclude : sequence of array, optional
        Per scan, the readings left out (:meth:`CellWiFiModel.batch`).

    Returns
    -------
    array (n_floors,)
        The floors' scores (``inf`` without scans).

    Examples
    --------
    A scan of AP ``zz`` only: the floor that knows it scores best (lowest).

    >>> from oil.fingerprint.cells import CellFingerprints
    >>> fp = CellFingerprints("F1", ("a", "b"), np.array([[0.0, 0.0], [10.0, 0.0]]),
    ...                       np.array([[60.0, 10.0], [10.0, 60.0]]), np.ones(2), 2.0)
    >>> fp2 = CellFingerprints("F2", ("zz",), np.zeros((1, 2)), np.array([[50.0]]),
    ...                        np.ones(1), 2.0)
    >>> floor_scores([CellWiFiModel(fp), CellWiFiModel(fp2)], [(["zz"], np.array([-50.0]))])
    array([6200.,    0.])
    """
    out = np.empty(len(models))
    for k, m in enumerate(models):
        d = m.sq_distance(m.batch(scans, exclude=exclude))
        out[k] = float(np.mean(d.min(axis=1))) if len(d) else np.inf
        if distances is not None:
            distances.append(d)
    return out


def posterior_positions(log_emis: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(S, 2) posterior-mean positions of softmax(log_emis) per row (a WiFi-only estimate
    uses the Gaussian part alone, ``-beta * D``: the outlier floor would pull every mean
    towards the middle of the floor).

    Parameters
    ----------
    log_emis : array (S, N)
        Log-weights of the N cells for each of S scans (any per-row constant).
    xy : array (N, 2)
        The cells' positions.

    Returns
    -------
    array (S, 2)
        The posterior-mean position of each scan.

    Examples
    --------
    >>> xy = np.array([[0.0, 0.0], [10.0, 0.0]])
    >>> posterior_positions(np.log([[1.0, 1.0], [1.0, 3.0]]), xy).tolist()
    [[5.0, 0.0], [7.5, 0.0]]
    """
    p = np.exp(log_emis - log_emis.max(axis=1, keepdims=True))
    p /= p.sum(axis=1, keepdims=True)
    return p @ xy
