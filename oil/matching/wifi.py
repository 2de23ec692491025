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

Optionally (``mixture``) the emission is a *mixture over the survey scans* instead of a
distance to each cell's kernel mean: with ``d_sj`` the squared distance between scan s and
training scan j (over the APs as above), ``w_cj`` the Gaussian position kernel between cell
c and scan j's placed position and ``m`` the m-estimate's weight of the floor's mean scan,

    p(s | c) = (sum_j w_cj k_sj exp(-beta d_sj) + m exp(-beta d_s,mean)) / (sum_j w_cj k_sj + m)

a kernel density estimate over the survey (a mixture of Gaussians, one per survey scan,
with the m-estimate's floor-mean component): a cell whose survey scans differ (the
surveyor's heading and body shadowing, different minutes) keeps each of them instead of
their blurred mean. ``k_sj = exp(c (cos(h_s - h_j) - 1))`` is an optional von Mises kernel
on the walking headings of the two scans (the phone is held flat in front, so the body
shadows the APs behind the walker; ``c = 0``: every survey scan alike). ``beta``, ``eps``
and ``c`` are fitted on held-out survey walks as the plain emission's are
(:meth:`CellWiFiModel.fit_mixture`).

Optionally (``blend`` in (0, 1]) the two are blended log-linearly, a weighted geometric
mean of the kernel-mean likelihood ``z_k`` (with the support variance, if any) and the
mixture's ``z_m`` (its own inverse temperature ``mixture_beta``):

    log p(s | c) = scale ((1 - w) z_k(s, c) + w z_m(s, c))     (outlier floor eps as before)

Each term is defined up to a per-scan constant only (both are tempered pseudo-likelihoods),
and a log-linear blend keeps it one; a linear mixture of the two densities would not (the
relative weight of its terms would move with each scan's constants). ``w``, ``scale`` and
``eps`` are fitted on held-out survey walks (:meth:`CellWiFiModel.fit_blend`), ``w = 0``
(the kernel-mean emission as it is) unless a blend scores better.

Optionally (``noise``, an :class:`APNoise`) the squared distance weighs each AP (and each
reading's level) by the inverse of its residual variance, a diagonal Gaussian (naive Bayes
over the APs, after the per-AP histograms of thesis Eq. 2.5):

    D_c = sum_a w_a h(x_a) (x_a - mu_ca)^2,   w_a = s0^2 / s_a^2

with ``s_a^2`` the AP's residual variance against the kernel mean on held-out survey walks
(shrunk towards the pooled ``s0^2``; :func:`oil.matching.emission.fit_ap_noise`) and
``h(x)`` a factor per level of the reading (not heard / heard weakly / heard strongly);
``w_a = h = 1``: the plain distance, bit for bit. Floor scores and the WiFi-only positions
stay on the plain distance.

Everything is a matrix product over (scans x APs) x (APs x cells), or (scans x survey
scans) x (survey scans x cells) for the mixture: no loop over cells.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from oil.fingerprint.cells import RSSI_FLOOR, CellFingerprints, PlacedScans, kernel_weights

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


@dataclass(frozen=True, eq=False)
class APNoise:
    """Per-AP weights of the emission's squared distance, and per reading level.

    The weight of AP ``a`` at a reading ``x`` is ``weight[a] * level[l(x)]`` with ``l(x)``
    0 where the scan does not hear ``a`` (``x = 0``), 1 for ``0 < x <= split`` (heard
    weakly) and 2 above (heard strongly).

    Parameters
    ----------
    ap_ids : tuple of str
        The access points of ``weight``.
    weight : array (A,)
        Each AP's weight ``w_a >= 0`` (the pooled residual variance over its own; 0: the
        AP left out of the distance). An AP not listed weighs 1.
    level : (float, float, float), default=(1.0, 1.0, 1.0)
        The factors ``h`` for not heard, heard weakly, heard strongly.
    split : float, default=25.0
        The weak / strong boundary in ``rssi + 100`` (25: -75 dBm).

    Examples
    --------
    >>> n = APNoise(("a", "b"), np.array([2.0, 0.5]), (1.0, 0.5, 1.0))
    >>> n.aligned(("b", "zz", "a")).tolist()
    [0.5, 1.0, 2.0]
    >>> APNoise.from_wire(n.to_wire()).level, n.power(0.5).weight.tolist()
    ((1.0, 0.5, 1.0), [1.4142135623730951, 0.7071067811865476])
    """

    ap_ids: tuple[str, ...]
    weight: np.ndarray  # (A,)
    level: tuple[float, float, float] = (1.0, 1.0, 1.0)
    split: float = 25.0

    def __post_init__(self) -> None:
        w = np.asarray(self.weight, float)
        if w.shape != (len(self.ap_ids),) or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError("APNoise.weight must be one finite weight >= 0 per AP")
        if len(self.level) != 3 or min(self.level) < 0 or not np.all(np.isfinite(self.level)):
            raise ValueError("APNoise.level must be three finite factors >= 0")
        object.__setattr__(self, "weight", w)
        object.__setattr__(self, "level", tuple(float(v) for v in self.level))

    def aligned(self, ap_ids: Sequence[str]) -> np.ndarray:
        """(len(ap_ids),) the weights of ``ap_ids`` (1 for an AP not listed)."""
        index = {b: j for j, b in enumerate(self.ap_ids)}
        return np.array([self.weight[index[b]] if b in index else 1.0 for b in ap_ids], float)

    def power(self, p: float) -> APNoise:
        """The weights and level factors to the power ``p`` (0: every weight 1)."""
        lv = tuple(float(v) ** p for v in self.level)
        return APNoise(self.ap_ids, self.weight**p, (lv[0], lv[1], lv[2]), self.split)

    @property
    def is_unit(self) -> bool:
        """Every weight and factor 1 (the plain distance)."""
        return bool(np.all(self.weight == 1.0)) and self.level == (1.0, 1.0, 1.0)

    def to_wire(self) -> dict[str, Any]:
        """A JSON object (the ``ap_noise`` of a served ``emission``)."""
        return {"ap_ids": list(self.ap_ids), "weight": [round(float(w), 6) for w in self.weight],
                "level": list(self.level), "split": self.split}  # fmt: skip

    @classmethod
    def from_wire(cls, doc: Mapping[str, Any]) -> APNoise:
        """From :meth:`to_wire`'s object."""
        lv = [float(v) for v in doc.get("level", (1.0, 1.0, 1.0))]
        return cls(tuple(str(b) for b in doc["ap_ids"]), np.asarray(doc["weight"], float),
                   (lv[0], lv[1], lv[2]), float(doc.get("split", 25.0)))  # fmt: skip


@dataclass(frozen=True, eq=False)
class ScanMixture:
    """The survey scans of a floor as the components of a mixture emission.

    Parameters
    ----------
    x : sparse (J, A)
        ``max(rssi + 100, 0)`` of each survey scan over the floor's APs.
    weight : sparse (N, J)
        The Gaussian position kernel ``w_cj`` between each cell and each scan's placed
        position (:func:`oil.fingerprint.cells.kernel_weights`).
    prior : array (A,)
        The floor's mean scan (the m-estimate's component).
    prior_weight : float
        Its weight ``m``.
    heading : array (J,), optional
        Each survey scan's walking heading (rad; NaN: unknown, weighs as any heading).

    Examples
    --------
    >>> from scipy import sparse
    >>> mix = ScanMixture(sparse.csr_matrix(np.array([[60.0, 0.0], [0.0, 60.0]])),
    ...                   sparse.csr_matrix(np.eye(2)), np.array([30.0, 30.0]), 0.05)
    >>> mix.n_scans, mix.support().tolist()
    (2, [1.0, 1.0])
    """

    x: sparse.csr_matrix  # (J, A)
    weight: sparse.csr_matrix  # (N, J)
    prior: np.ndarray  # (A,)
    prior_weight: float
    heading: np.ndarray | None = None  # (J,)

    @property
    def n_scans(self) -> int:
        return int(self.x.shape[0])

    @classmethod
    def from_survey(
        cls,
        fingerprints: CellFingerprints,
        placed: PlacedScans,
        heading: np.ndarray | None = None,
        bandwidth: float | None = None,
    ) -> ScanMixture:
        """The mixture of a floor's placed survey scans, with the cells, bandwidth, floor
        mean and ``m`` of its kernel-mean ``fingerprints`` (fitted on the same scans).

        Parameters
        ----------
        fingerprints : CellFingerprints
            The cells' kernel-mean fingerprints
            (:func:`~oil.fingerprint.cells.fit_cell_fingerprints`).
        placed : PlacedScans
            The survey scans they were fitted on (the same APs).
        heading : array (J,), optional
            Each placed scan's walking heading (rad).
        bandwidth : float, optional
            The position kernel (m; default the fingerprints'). It bounds how sharp the
            mixture can be in space: a scan matching one survey scan exactly still gives
            a cell ``r`` m away about ``exp(-r^2 / 2 bandwidth^2)`` of the likelihood.

        Returns
        -------
        ScanMixture

        Examples
        --------
        >>> from oil.fingerprint.cells import PlacedScans
        >>> from scipy import sparse
        >>> fp = CellFingerprints("F1", ("a",), np.array([[0.0, 0.0], [9.0, 0.0]]),
        ...                       np.array([[50.0], [10.0]]), np.ones(2), 1.5,
        ...                       prior=np.array([30.0]), prior_weight=0.05)
        >>> placed = PlacedScans(("a",), sparse.csr_matrix(np.array([[50.0]])),
        ...                      np.array([[0.0, 0.0]]), np.zeros(1, int))
        >>> ScanMixture.from_survey(fp, placed).weight.toarray().tolist()
        [[1.0], [0.0]]
        """
        if tuple(placed.ap_ids) != tuple(fingerprints.ap_ids):
            raise ValueError("the placed scans and the fingerprints must share their APs")
        a = len(fingerprints.ap_ids)
        prior = fingerprints.prior if fingerprints.prior is not None else np.zeros(a)
        w = kernel_weights(fingerprints.xy, placed.xy, bandwidth or fingerprints.bandwidth)
        return cls(
            placed.x.tocsr().astype(np.float32), w.tocsr(), np.asarray(prior, float),
            float(fingerprints.prior_weight),
            None if heading is None else np.asarray(heading, float),
        )  # fmt: skip

    def support(self) -> np.ndarray:
        """(N,) each cell's kernel weight ``sum_j w_cj``."""
        return np.asarray(self.weight.sum(axis=1)).ravel()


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
    mixture : ScanMixture, optional
        Emit by the mixture over the survey scans (:meth:`mixture_emission`) instead of
        the distance to the cells' kernel means; floor scores and WiFi-only positions
        stay on the kernel means.
    heading_kappa : float, default=0.0
        The mixture's von Mises concentration on the heading difference (0: none).
    blend : float, default=0.0
        With ``mixture`` and ``mixture_beta``, the log-linear weight ``w`` of the mixture
        against the kernel-mean emission (:meth:`blend_emission`); 0: no blend (the
        mixture alone if ``mixture`` is given without ``mixture_beta``).
    blend_scale : float, default=1.0
        The blend's factor on both log-likelihoods.
    mixture_beta : float, optional
        The mixture's inverse temperature in the blend (``beta`` stays the kernel mean's).
    noise : APNoise, optional
        Per-AP (and per-level) weights of the kernel-mean emission's squared distance
        (:meth:`emission_distance`; not with the mixture); floor scores and WiFi-only
        positions stay on the plain :meth:`sq_distance`.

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

    As a mixture over two survey scans, one placed on each cell, with the floor's mean
    scan (35, 35) at weight 0.05 and no outlier floor: cell 1 explains the first scan only
    by its floor-mean component, ``log(0.05 exp(-10.58)) - log(exp(-0.08)) = -13.5``:

    >>> from scipy import sparse
    >>> mix = ScanMixture(sparse.csr_matrix(fp.mu.astype(float)), sparse.csr_matrix(np.eye(2)),
    ...                   np.array([35.0, 35.0]), 0.05)
    >>> m = CellWiFiModel(fp, beta=0.01, eps=0.0, mixture=mix)
    >>> m.mixture_distance(batch).tolist()  # to survey scans 0, 1 and the floor mean
    [[8.0, 4608.0, 1058.0], [8125.0, 2625.0, 4125.0]]
    >>> m.mixture_emission(batch).round(2).tolist()
    [[0.0, -13.5], [-18.0, 0.0]]

    Blended half and half with the kernel-mean emission (beta 0.01 each, no outlier
    floor), the geometric mean of the two: the first scan at cell 1 is
    ``0.5 (-0.01 (4608 - 8)) + 0.5 (-13.5)``:

    >>> b = CellWiFiModel(fp, beta=0.01, eps=0.0, mixture=mix, mixture_beta=0.01, blend=0.5)
    >>> b.blend_emission(batch).round(2).tolist()
    [[0.0, -29.75], [-36.5, 0.0]]
    """

    def __init__(
        self,
        fingerprints: CellFingerprints,
        beta: float = DEFAULT_BETA,
        eps: float = 1e-4,
        *,
        kappa: float = 0.0,
        alpha: float = 0.0,
        mixture: ScanMixture | None = None,
        heading_kappa: float = 0.0,
        blend: float = 0.0,
        blend_scale: float = 1.0,
        mixture_beta: float | None = None,
        noise: APNoise | None = None,
    ) -> None:
        if beta <= 0 or not 0 <= eps < 1 or min(kappa, alpha, heading_kappa) < 0:
            raise ValueError("beta must be > 0, eps in [0, 1), kappa, alpha and heading_kappa >= 0")
        mb = 1.0 if mixture_beta is None else mixture_beta
        if not 0 <= blend <= 1 or blend_scale <= 0 or mb <= 0:
            raise ValueError("blend must be in [0, 1], blend_scale and mixture_beta > 0")
        if blend > 0 and (mixture is None or mixture_beta is None):
            raise ValueError("a blend needs a mixture and its mixture_beta")
        if noise is not None and mixture is not None:
            raise ValueError("per-AP noise weights the kernel-mean emission: not with a mixture")
        self.fingerprints = fingerprints
        self.beta = beta
        self.eps = eps
        self.kappa = kappa
        self.alpha = alpha
        self.mixture = mixture
        self.heading_kappa = heading_kappa
        self.blend = blend
        self.blend_scale = blend_scale
        self.mixture_beta = mixture_beta
        self.point_beta = 10 * beta
        self.index_ = {b: j for j, b in enumerate(fingerprints.ap_ids)}
        self.mu_ = np.ascontiguousarray(fingerprints.mu, dtype=np.float32)
        self.mu_t_ = np.ascontiguousarray(self.mu_.T)  # (A, N) for sparse @ dense
        self.mu_sq_ = (self.mu_.astype(np.float64) ** 2).sum(axis=1)
        self._mu_sq_t: np.ndarray | None = None  # (A, N) mu^2, made when first needed
        self.noise = noise
        self.ap_weight_: np.ndarray | None = None  # (A,) w_a over this floor's APs
        if noise is not None:
            g = noise.aligned(fingerprints.ap_ids)
            self.ap_weight_ = g
            g32 = g.astype(np.float32)
            # w_a mu_ca^2 summed as mu_sq_ is (so unit weights give the same bits)
            self.mu_sq_w_ = ((self.mu_.astype(np.float64) ** 2) * g[None, :]).sum(axis=1)
            self.mu_sq_w_t_ = np.ascontiguousarray((self.mu_t_ * self.mu_t_) * g32[:, None])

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

    def emission_distance(self, batch: ScanBatch) -> np.ndarray:
        """(S, N) the distance the emission uses: :meth:`sq_distance`, or with ``noise`` the
        weighted ``sum_a w_a h(x_a) (x_a - mu_ca)^2`` (module doc) plus the unknown APs'
        energy (unweighted: the same for every cell). A left-out reading's AP counts on
        neither side, as in :meth:`sq_distance`."""
        if self.noise is None or self.ap_weight_ is None:
            return self.sq_distance(batch)
        h0, h1, h2 = self.noise.level
        x = batch.x.tocsr()
        vals = np.asarray(x.data, np.float64)
        h = np.where(vals <= 0, h0, np.where(vals > self.noise.split, h2, h1))
        w = self.ap_weight_[x.indices] * h  # each stored reading's weight
        xw = sparse.csr_matrix((vals * w, x.indices, x.indptr), shape=x.shape)
        sq = sparse.csr_matrix((vals * vals * w, x.indices, x.indptr), shape=x.shape)
        x_sq = np.asarray(sq.sum(axis=1)).ravel() + batch.foreign
        cross = np.asarray(xw.astype(np.float32) @ self.mu_t_, dtype=np.float64)
        d = x_sq[:, None] - 2.0 * cross + h0 * self.mu_sq_w_[None, :]
        if not h1 == h2 == h0:  # the heard readings' mu^2 terms at their own level's factor
            dh = sparse.csr_matrix(((h - h0).astype(np.float32), x.indices, x.indptr),
                                   shape=x.shape)  # fmt: skip
            d += np.asarray(dh @ self.mu_sq_w_t_, dtype=np.float64)
        if batch.masked is not None:  # the left-out APs' mu^2 terms (not heard: h0)
            d -= h0 * np.asarray(batch.masked @ self.mu_sq_w_t_, dtype=np.float64)
        return np.maximum(d, 0.0)

    def log_emission(self, batch: ScanBatch) -> np.ndarray:
        """(S, N) robust log p(scan | cell), up to a per-scan constant:
        ``log(eps + (1 - eps) exp(-beta (D_c - min D)))`` (D: :meth:`emission_distance`)."""
        return self.emission(self.emission_distance(batch))

    def emission(self, d: np.ndarray) -> np.ndarray:
        """:meth:`log_emission` from precomputed squared distances ``d`` (S, N)."""
        if self.kappa > 0:
            v = self.support_variance()
            return _robust_z(-self.beta * d / v - self.alpha * np.log(v), self.eps)
        return _robust(d, self.beta, self.eps)

    def kernel_loglik(self, d: np.ndarray) -> np.ndarray:
        """(S, N) the kernel-mean emission's log-likelihood from squared distances ``d``,
        without the outlier floor, up to a per-scan constant (the blend's ``z_k``)."""
        if self.kappa > 0:
            v = self.support_variance()
            return -self.beta * d / v - self.alpha * np.log(v)
        return -self.beta * (d - d.min(axis=1, keepdims=True))

    def blend_emission(
        self, batch: ScanBatch, d: np.ndarray | None = None, heading: np.ndarray | None = None
    ) -> np.ndarray:
        """(S, N) the log-linear blend (module doc) with the outlier floor ``eps``:
        ``scale ((1 - w) z_k + w z_m)``; ``d`` the kernel-mean distances if computed."""
        if self.mixture_beta is None:
            raise ValueError("a blend needs mixture_beta")
        d = self.sq_distance(batch) if d is None else d
        z_m = self.mixture_loglik(self.mixture_distance(batch), self.mixture_beta, heading)
        return _robust_z(_blend(self.kernel_loglik(d), z_m, self.blend, self.blend_scale),
                         self.eps)  # fmt: skip

    def fit_blend(
        self,
        batch: ScanBatch,
        true_xy: np.ndarray,
        heading: np.ndarray | None = None,
        radius: float = 3.0,
        weights: Sequence[float] = (0.25, 0.5, 0.75, 1.0),
        scales: Sequence[float] = (0.5, 0.71, 1.0, 1.41, 2.0),
        epss: np.ndarray | None = None,
        max_scans: int = 300,
    ) -> tuple[float, float, float]:
        """The blend's (w, scale, eps) maximising the mean log posterior mass of the cells
        within ``radius`` m of held-out scans' true positions (the objective of
        :meth:`fit_beta`), this model's kernel-mean parameters and ``mixture_beta`` as
        they are (each fitted on the same scans alone); ``w = 0`` (this model's
        kernel-mean emission unchanged: scale 1, its ``eps``) unless a blend of
        ``weights`` x ``scales`` x ``epss`` scores better (a 0 in ``weights``: the
        kernel-mean emission rescaled, ``eps`` refitted). Sets and returns them."""
        if self.mixture_beta is None:
            raise ValueError("a blend needs mixture_beta")
        pick = _subsample_index(batch.x.shape[0], max_scans)
        batch, true_xy = _take(batch, pick), true_xy[pick]
        heading = None if heading is None else np.asarray(heading, float)[pick]
        mask = self._near_mask(true_xy, radius)
        ok = mask.any(axis=1)
        rows = np.flatnonzero(ok)
        batch, mask = _take(batch, rows), mask[ok]
        heading = None if heading is None else heading[ok]
        z_k = self.kernel_loglik(self.sq_distance(batch))
        z_m = self.mixture_loglik(self.mixture_distance(batch), self.mixture_beta, heading)
        epss = np.array([1e-6, 1e-4, 1e-3, 1e-2]) if epss is None else epss
        best = _mass_scores(z_k, mask, np.array([self.eps]))[0]
        arg = (0.0, 1.0, self.eps)
        for w in weights:
            for sc in scales:
                scores = _mass_scores(_blend(z_k, z_m, float(w), float(sc)), mask, epss)
                for e, score in zip(epss, scores, strict=True):
                    if score > best:
                        best, arg = score, (float(w), float(sc), float(e))
        self.blend, self.blend_scale, self.eps = arg
        return arg

    def mixture_distance(self, batch: ScanBatch) -> np.ndarray:
        """(S, J + 1) squared distances of the scans to each survey scan of the mixture and,
        last, to the floor's mean scan (the unknown APs' energy included, the left-out
        readings' APs counting on neither side)."""
        mix = self._need_mixture()
        x = batch.x.astype(np.float64)
        y = sparse.vstack([mix.x, sparse.csr_matrix(mix.prior[None, :])]).tocsr()
        y = y.astype(np.float64)
        x_sq = np.asarray(x.multiply(x).sum(axis=1)).ravel() + batch.foreign
        y_sq = np.asarray(y.multiply(y).sum(axis=1)).ravel()
        d = x_sq[:, None] - 2.0 * (x @ y.T).toarray() + y_sq[None, :]
        if batch.masked is not None:  # the left-out APs' terms of the survey scans
            d -= (batch.masked.astype(np.float64) @ y.multiply(y).T).toarray()
        return np.maximum(d, 0.0)

    def mixture_loglik(
        self,
        dj: np.ndarray,
        beta: float | None = None,
        heading: np.ndarray | None = None,
        heading_kappa: float | None = None,
    ) -> np.ndarray:
        """(S, N) ``log p(s | c)`` of the mixture (module doc) from :meth:`mixture_distance`
        ``dj``, without the outlier floor; ``heading`` (S,) the scans' walking headings
        (NaN or None: unknown) for the von Mises weights (``beta``, ``heading_kappa``:
        this model's unless given)."""
        mix = self._need_mixture()
        b = self.beta if beta is None else beta
        c = self.heading_kappa if heading_kappa is None else heading_kappa
        z = -b * dj
        top = z.max(axis=1, keepdims=True)
        e = np.exp(z - top)  # (S, J + 1), 1 at each scan's nearest component
        k = self._heading_weights(heading, c, len(dj))
        w = mix.weight
        m = mix.prior_weight
        if k is None:
            num = (w @ e[:, :-1].T).T + m * e[:, -1:]
            den = mix.support()[None, :] + m
        else:
            num = (w @ (e[:, :-1] * k).T).T + m * e[:, -1:]
            den = (w @ k.T).T + m
        with np.errstate(divide="ignore"):
            return np.log(num) - np.log(np.maximum(den, 1e-300)) + top

    def mixture_emission(self, batch: ScanBatch, heading: np.ndarray | None = None) -> np.ndarray:
        """(S, N) the mixture's robust log emission (outlier floor ``eps``), up to a
        per-scan constant."""
        return _robust_z(self.mixture_loglik(self.mixture_distance(batch), heading=heading),
                         self.eps)  # fmt: skip

    def scan_emission(
        self, batch: ScanBatch, d: np.ndarray | None = None, heading: np.ndarray | None = None
    ) -> np.ndarray:
        """(S, N) the emission this model is set up for: the blend's if ``blend`` > 0, the
        mixture's if it has one (without ``mixture_beta``), else :meth:`emission` of the
        kernel-mean distances ``d`` (the plain :meth:`sq_distance`, computed if not given;
        with ``noise`` the weighted :meth:`emission_distance` is computed instead)."""
        if self.mixture is not None and self.blend > 0:
            return self.blend_emission(batch, d, heading)
        if self.mixture is not None and self.mixture_beta is None:
            return self.mixture_emission(batch, heading)
        if self.noise is not None:
            return self.emission(self.emission_distance(batch))
        return self.emission(self.sq_distance(batch) if d is None else d)

    def reading_shift(
        self,
        scans: Sequence[tuple[Sequence[str], np.ndarray]],
        own_bin: Sequence[np.ndarray],
        scan_bin: np.ndarray,
        n_bins: int,
        *,
        exclude: Sequence[np.ndarray] | None = None,
    ) -> np.ndarray:
        """(n_bins, N) what moves each heard reading's share of its scan's kernel-mean
        log-likelihood from the scan's bin to its own (the test side of the twelfth round
        of docs/mall.md). The squared distance decomposes over APs,
        ``D_sc = ||mu_c||^2 + foreign_s + sum_{a heard} (x_sa^2 - 2 x_sa mu_ca)``, so its
        log-likelihood ``-beta D_sc / v_c`` splits into a part per heard reading,
        ``-beta (x_sa^2 - 2 x_sa mu_ca) / v_c``; added to :meth:`scan_emission` binned at
        ``scan_bin``, the returned array takes those parts out of the scan's bin and puts
        them into each reading's ``own_bin`` (the scan's total, with its outlier floor,
        is unchanged: all in one bin it is zero). Only for the kernel-mean emission.

        Parameters
        ----------
        scans : sequence of (sequence of str, numpy.ndarray)
            The scans' BSSIDs and RSSI (dBm), as :meth:`batch` takes them.
        own_bin : sequence of numpy.ndarray
            Per scan, each reading's time bin (aligned with its BSSIDs).
        scan_bin : numpy.ndarray
            (S,) each scan's bin (where its emission enters).
        n_bins : int
            The walk's bins.
        exclude : sequence of numpy.ndarray, optional
            Per scan, the readings left out (:meth:`batch`'s ``exclude``).

        Returns
        -------
        numpy.ndarray

        Examples
        --------
        Two cells, AP ``a`` strong at cell 0; one scan binned at 1 whose reading of ``a``
        was heard in bin 0: bin 0 gains ``beta (2 x mu_c - x^2)`` (x = 58), bin 1 loses as
        much:

        >>> from oil.fingerprint.cells import CellFingerprints
        >>> fp = CellFingerprints("F1", ("a",), np.zeros((2, 2)), np.array([[60.0], [10.0]]),
        ...                       np.ones(2), 2.0)
        >>> m = CellWiFiModel(fp, beta=0.01)
        >>> m.reading_shift([(["a"], np.array([-42.0]))], [np.array([0])], np.array([1]),
        ...                 2).round(2).tolist()
        [[35.96, -22.04], [-35.96, 22.04]]
        """
        if self.mixture is not None:
            raise ValueError("reading_shift is for the kernel-mean emission (no mixture)")
        rows, cols, vals = [], [], []
        for i, (bssids, rssi) in enumerate(scans):
            v = np.maximum(np.asarray(rssi, float) - RSSI_FLOOR, 0.0)
            idx = np.array([self.index_.get(b, -1) for b in bssids], dtype=np.int64)
            ok = idx >= 0
            if exclude is not None:
                ok &= ~np.asarray(exclude[i], bool)
            # one reading per AP, the strongest (as :meth:`batch` keeps it)
            j = np.flatnonzero(ok)[np.argsort(-v[ok], kind="stable")]
            _, first = np.unique(idx[j], return_index=True)
            j = j[first]
            own = np.clip(np.asarray(own_bin[i], np.int64)[j], 0, n_bins - 1)
            moved = own != int(scan_bin[i])  # the others stay: exactly nothing to add
            j, own = j[moved], own[moved]
            rows += [own, np.full(len(j), int(scan_bin[i]))]
            cols += [idx[j], idx[j]]
            vals += [v[j], -v[j]]
        r, c, x = (np.concatenate(a) if a else np.empty(0) for a in (rows, cols, vals))
        h = sparse.csr_matrix((x, (r.astype(np.int64), c.astype(np.int64))),
                              shape=(n_bins, self.mu_.shape[1]))  # fmt: skip
        q = np.bincount(r.astype(np.int64), np.sign(x) * x * x, minlength=n_bins)
        z = q[:, None] - 2.0 * np.asarray(h @ self.mu_t_, dtype=np.float64)
        v_c = self.support_variance() if self.kappa > 0 else np.ones(self.n_cells)
        return -self.beta * z / v_c[None, :]

    def _need_mixture(self) -> ScanMixture:
        if self.mixture is None:
            raise ValueError("this model has no ScanMixture")
        return self.mixture

    def _heading_weights(self, heading: np.ndarray | None, c: float, n: int) -> np.ndarray | None:
        """(S, J) von Mises weights ``exp(c (cos(h_s - h_j) - 1))``, 1 where a heading is
        unknown; None when ``c`` is 0 or nothing is known."""
        hj = self._need_mixture().heading
        if c <= 0 or heading is None or hj is None:
            return None
        k = np.exp(c * (np.cos(np.asarray(heading, float)[:, None] - hj[None, :]) - 1.0))
        return np.where(np.isfinite(k), k, 1.0).reshape(n, len(hj))

    def fit_mixture(
        self,
        batch: ScanBatch,
        true_xy: np.ndarray,
        heading: np.ndarray | None = None,
        radius: float = 3.0,
        betas: np.ndarray | None = None,
        epss: np.ndarray | None = None,
        heading_kappas: Sequence[float] = (0.0,),
        max_scans: int = 300,
    ) -> tuple[float, float, float]:
        """The mixture's (beta, eps, heading_kappa) maximising the mean log posterior mass
        of the cells within ``radius`` m of held-out scans' true positions (the objective
        of :meth:`fit_beta`; the mixture must not hold those scans); sets and returns them.
        """
        pick = _subsample_index(batch.x.shape[0], max_scans)
        batch = _take(batch, pick)
        true_xy = true_xy[pick]
        heading = None if heading is None else np.asarray(heading, float)[pick]
        mask = self._near_mask(true_xy, radius)
        ok = mask.any(axis=1)
        dj, mask = self.mixture_distance(batch)[ok], mask[ok]
        heading = None if heading is None else heading[ok]
        betas = np.geomspace(1e-5, 1e-1, 17) if betas is None else betas
        epss = np.array([1e-6, 1e-4, 1e-3, 1e-2]) if epss is None else epss
        best, arg = -np.inf, (self.beta, self.eps, 0.0)
        for c in heading_kappas:
            for b in betas:
                z = self.mixture_loglik(dj, float(b), heading, float(c))
                for e, score in zip(epss, _mass_scores(z, mask, epss), strict=True):
                    if score > best:
                        best, arg = score, (float(b), float(e), float(c))
        self.beta, self.eps, self.heading_kappa = arg
        return arg

    def _near_mask(self, true_xy: np.ndarray, radius: float) -> np.ndarray:
        """(S, N) the cells within ``radius`` of each true position."""
        near = cKDTree(self.fingerprints.xy).query_ball_point(true_xy, radius)
        rows = np.repeat(np.arange(len(true_xy)), [len(n) for n in near])
        cols = np.concatenate([np.asarray(n, dtype=np.int64) for n in near] or [np.empty(0, int)])
        mask = np.zeros((len(true_xy), self.n_cells), bool)
        mask[rows, cols] = True
        return mask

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
        joint_eps: bool = False,
    ) -> tuple[float, float]:
        """The (beta, eps) maximising the mean log posterior mass of the cells within
        ``radius`` m of the true positions of held-out scans (their fingerprints must not
        include them); sets and returns them. At most ``max_scans`` scans (evenly spaced)
        are scored. With ``kappas``, the support variance's ``kappa`` and ``alpha`` (of
        ``alphas``) are fitted too, with ``beta`` and at the plain fit's ``eps``, and kept
        if they score better than the plain emission (``kappa = 0``); with ``joint_eps``,
        ``eps`` (of ``epss``) is searched with them instead (docs/mall.md, tenth round: the
        plain fit's ``eps`` need not suit the support variance). The grid is scored
        fast (:func:`_grid_mass_scores`: 13-65 times faster on the mall's floors, measured)
        and the choice is the plain loops' over the grid, which only rescore near ties
        (:func:`_first_best`)."""
        batch, true_xy = _subsample(batch, true_xy, max_scans)
        d = self.emission_distance(batch)
        mask = self._near_mask(true_xy, radius)
        ok = mask.any(axis=1)
        d, mask = d[ok], mask[ok]
        betas = np.geomspace(1e-4, 1e-1, 13) if betas is None else np.asarray(betas, float)
        epss = np.array([1e-6, 1e-4, 1e-3, 1e-2]) if epss is None else np.asarray(epss, float)
        # every grid point scored fast on the distinct cells (_grid_mass_scores); the plain
        # loops' scores (_mass_scores) only for points within a hair of the best, so the
        # choice is the loops' (beta x eps, then kappa x alpha x beta at the best eps)
        rep, group = _cell_groups(d, np.asarray(self.fingerprints.weight, float))
        count, d_rep = np.bincount(group, minlength=len(rep)), d[:, rep]
        rows, cols = np.nonzero(mask)
        near = rows, group[cols]
        delta = d - d.min(axis=1, keepdims=True)
        plain = _grid_mass_scores(d_rep, count, near, np.ones(len(rep)), betas, np.zeros(1), epss)
        by_beta: dict[int, list[float]] = {}

        def plain_exact(i: int) -> float:
            j, e = divmod(i, len(epss))
            if j not in by_beta:
                by_beta[j] = _mass_scores(-float(betas[j]) * delta, mask, epss)
            return by_beta[j][e]

        i = _first_best(plain[0], plain_exact)
        arg = (self.beta, self.eps, 0.0, 0.0)
        if i is not None:
            arg = (float(betas[i // len(epss)]), float(epss[i % len(epss)]), 0.0, 0.0)
        e0 = epss if joint_eps else np.array([arg[1]])
        if len(kappas) and len(alphas):
            v_cells = [self.support_variance(float(k)) for k in kappas]
            fast = np.stack([
                _grid_mass_scores(d_rep, count, near, v[rep], betas, np.asarray(alphas, float), e0)
                for v in v_cells
            ])  # fmt: skip  # (K, A, B, E): the loops' order, eps innermost
            by_kab: dict[tuple[int, int, int], list[float]] = {}

            def support_exact(j: int) -> float:  # 0: the plain fit's best, then the grid
                if j == 0:
                    return -np.inf if i is None else plain_exact(i)
                k, a, b, e = (int(x) for x in np.unravel_index(j - 1, fast.shape))
                if (k, a, b) not in by_kab:
                    v = v_cells[k]
                    z = -float(betas[b]) * d / v - float(alphas[a]) * np.log(v)
                    by_kab[k, a, b] = _mass_scores(z, mask, e0)
                return by_kab[k, a, b][e]

            incumbent = -np.inf if i is None else plain[0].flat[i]
            j = _first_best(np.r_[incumbent, fast.ravel()], support_exact)
            if j:
                k, a, b, e = (int(x) for x in np.unravel_index(j - 1, fast.shape))
                arg = (float(betas[b]), float(e0[e]), float(kappas[k]), float(alphas[a]))
        self.beta, self.eps, self.kappa, self.alpha = arg
        return arg[0], arg[1]

    def mass_score(
        self, batch: ScanBatch, true_xy: np.ndarray, radius: float = 3.0, max_scans: int = 300
    ) -> float:
        """:meth:`fit_beta`'s objective at this model's parameters: the mean log posterior
        mass of the cells within ``radius`` m of the true positions of held-out scans (the
        same scans: at most ``max_scans``, evenly spaced, those with a cell that near)."""
        batch, true_xy = _subsample(batch, true_xy, max_scans)
        mask = self._near_mask(true_xy, radius)
        ok = mask.any(axis=1)
        d = self.emission_distance(_take(batch, np.flatnonzero(ok)))
        z = self.kernel_loglik(d)
        return _mass_scores(z, mask[ok], np.array([self.eps]))[0]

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


def _subsample_index(n: int, max_scans: int) -> np.ndarray:
    """At most ``max_scans`` of ``n`` indices, evenly spaced."""
    if n <= max_scans:
        return np.arange(n)
    return np.linspace(0, n - 1, max_scans).astype(int)


def _take(batch: ScanBatch, rows: np.ndarray) -> ScanBatch:
    masked = None if batch.masked is None else batch.masked[rows]
    return ScanBatch(batch.x[rows], batch.foreign[rows], masked)


def _subsample(
    batch: ScanBatch, true_xy: np.ndarray, max_scans: int
) -> tuple[ScanBatch, np.ndarray]:
    """At most ``max_scans`` scans, evenly spaced, with their left-out readings' mask."""
    pick = _subsample_index(batch.x.shape[0], max_scans)
    if len(pick) == batch.x.shape[0]:
        return batch, true_xy
    return _take(batch, pick), true_xy[pick]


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


#: How far (relative, at least absolute) below the fast best score a grid point still
#: counts as a rival, rescored exactly: far above :func:`_grid_mass_scores`' error (at
#: most 2e-15 relative over the grids of every mall floor).
_RESCORE_TOL = 1e-8


def _first_best(fast: np.ndarray, exact: Callable[[int], float]) -> int | None:
    """The flat index a loop ``if exact(i) > best`` (from ``best = -inf``) over the grid in
    flat order ends with (None: no point scores above -inf), from the approximate scores
    ``fast``: ``exact`` is called only on the points within :data:`_RESCORE_TOL` of the
    best fast score (or not finite), and not at all when one point alone is; the same
    answer whenever ``|fast - exact| < _RESCORE_TOL / 2`` (relative)."""
    f = fast.ravel()
    top = float(np.max(f[np.isfinite(f)], initial=-np.inf))
    tol = _RESCORE_TOL * max(1.0, abs(top)) if np.isfinite(top) else np.inf
    rivals = np.flatnonzero(~(f < top - tol))  # NaN included
    if len(rivals) == 1 and np.isfinite(f[rivals[0]]):
        return int(rivals[0])
    best, pick = -np.inf, None
    for i in rivals:
        score = exact(int(i))
        if score > best:
            best, pick = score, int(i)
    return pick


def _cell_groups(d: np.ndarray, weight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cells with bitwise-equal distances ``d`` (S, N) and ``weight`` (N,) as groups:
    one representative column per group and each cell's group (N,). The cells no survey
    scan reaches share the floor's mean scan, and so their distances: on the mall's
    floors, 870-1,200 groups for 6,500-19,000 cells (20 walks)."""
    key = np.c_[np.random.default_rng(0).standard_normal(len(d)) @ d, weight]
    _, first, group = np.unique(key, axis=0, return_index=True, return_inverse=True)
    group = group.ravel()
    # a cell that only shares its group's key is a group of its own
    odd = np.flatnonzero(np.any(d != d[:, first[group]], axis=0) | (weight != weight[first[group]]))
    group[odd] = len(first) + np.arange(len(odd))
    return np.r_[first, odd], group


def _front(u: np.ndarray, block: int = 64) -> np.ndarray:
    """(S, F) per row, columns holding every cell that no cell to its left beats on ``u``
    (padded with column 0): with the columns by ascending ``key``, the only cells where
    ``-b u - a key`` (b, a >= 0) can be largest (a cell left out has one to its left, in
    an earlier block of ``block`` columns, with smaller ``u`` and ``key``)."""
    n_rows, n = u.shape
    block_min = np.minimum.reduceat(u, np.arange(0, n, block), axis=1)
    before = np.full(block_min.shape, np.inf)
    before[:, 1:] = np.minimum.accumulate(block_min, axis=1)[:, :-1]
    rows, cols = np.nonzero(u < np.repeat(before, block, axis=1)[:, :n])
    counts = np.bincount(rows, minlength=n_rows)
    out = np.zeros((n_rows, int(counts.max(initial=1))), np.int64)
    out[rows, np.arange(len(rows)) - np.repeat(np.cumsum(counts) - counts, counts)] = cols
    return out


def _grid_mass_scores(
    d: np.ndarray,
    count: np.ndarray,
    near: tuple[np.ndarray, np.ndarray],
    v: np.ndarray,
    betas: np.ndarray,
    alphas: np.ndarray,
    epss: np.ndarray,
) -> np.ndarray:
    """(A, B, E) :func:`_mass_scores` of ``z = -b d / v - a log v`` for every alpha, beta
    and eps, to about 1e-15 relative (NaN where it cannot be trusted), at one ``exp`` of
    ``-b d / v`` per beta instead of one per (alpha, beta), and none on negligible cells.
    The columns of ``d`` (S, G) and ``v`` (G,) are groups of ``count`` equal cells
    (:func:`_cell_groups`); ``near`` the rows (ascending, each at least once) and groups
    of the near cells.

    ``exp(z_c - max z) = exp(-b u_c) w_c / M`` with ``u_c = d_c / v_c - min u``,
    ``w_c = exp(-a (log v_c - l_ref)) <= 1`` and ``M = max_c exp(-b u_c) w_c``, taken over
    the cells of :func:`_front` (all cells for ``a < 0``); the sum over all cells is a
    matrix product with the (G, A) ``count * w``, over the near cells a sum of gathered
    values. A cell with ``b u_c > T = log N + max |a| (max - min log v) + 40`` is left out
    of the sum over all cells (or counted as ``exp(-T)``): it moves the sum by less than
    ``exp(-40)`` relatively, the sum being at least ``M >= exp(-|a| (max - min log v))``.
    """
    n_rows, n_groups = d.shape
    n = float(np.sum(count))
    out = np.full((len(alphas), len(betas), len(epss)), np.nan)
    finite = np.isfinite(d).all() and np.isfinite(v).all() and np.isfinite(alphas).all()
    if n_rows == 0 or not len(alphas) or not len(betas) or not finite:
        return out  # every point rescored exactly
    order = np.argsort(v, kind="stable")  # the columns by ascending log v, for the front
    rows, cols = near
    if np.any(order != np.arange(n_groups)):
        d, v, count = d[:, order], v[order], count[order]
        cols = np.argsort(order)[cols]
    u = d / v[None, :]
    u -= u.min(axis=1, keepdims=True)
    lv = np.log(v)
    lref = np.where(alphas >= 0, lv[0], lv[-1])
    w = np.exp(-np.outer(lv, alphas) + alphas * lref)  # (G, A), each column's max 1
    big_t = np.log(n) + float(np.max(np.abs(alphas))) * float(lv[-1] - lv[0]) + 40.0
    front = _front(u)
    u_f, lv_f = u[np.arange(n_rows)[:, None], front], lv[front]
    n_near = np.bincount(rows, minlength=n_rows).astype(float)
    starts = np.searchsorted(rows, np.arange(n_rows))
    u_near, w_near, w_all = u[rows, cols], w[cols], w * count[:, None]
    flat, buf = u.ravel(), np.empty_like(u)
    kept: tuple[np.ndarray, np.ndarray] | None = None  # (flat index, u) of the cells summed
    for j in np.argsort(betas, kind="stable"):  # ascending: fewer cells count each time
        b = float(betas[j])
        if not (np.isfinite(b) and b >= 0):
            continue  # the front needs b >= 0: rescored exactly
        thr = big_t / b if b > 0 else np.inf
        if kept is None and np.count_nonzero(flat[::17] < thr) * 3 < len(flat[::17]):
            idx = np.flatnonzero(flat < thr)
            kept = idx, flat[idx]
        if kept is None:  # most cells count: all of them, the negligible ones as exp(-T)
            np.minimum(u, thr, out=buf)
            buf *= -b
            g_all = np.exp(buf, out=buf) @ w_all  # (S, A)
        else:
            keep = kept[1] < thr
            kept = idx, uk = kept[0][keep], kept[1][keep]
            ptr = np.searchsorted(idx, np.arange(n_rows + 1) * n_groups)
            g = sparse.csr_matrix((np.exp(-b * uk), idx % n_groups, ptr), shape=d.shape)
            g_all = g @ w_all
        g_near = np.add.reduceat(np.exp(-b * u_near)[:, None] * w_near, starts, axis=0)
        out[:, j, :] = _beta_block(b, (g_all, g_near), (u, lv, u_f, lv_f, lref), alphas,
                                   (n_near, n), epss)  # fmt: skip
    return out


def _beta_block(
    b: float,
    sums: tuple[np.ndarray, np.ndarray],
    peaks: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    alphas: np.ndarray,
    counts: tuple[np.ndarray, float],
    epss: np.ndarray,
) -> np.ndarray:
    """:func:`_grid_mass_scores`' (A, E) block at one beta ``b``: from the sums over all
    and over the near cells ``sums`` ((S, A) each, before dividing by each row's peak
    ``M``), the peaks found from ``peaks`` = (u, log v, u and log v on the front, l_ref),
    ``counts`` = (near cells per row, all cells); NaN where a peak underflows."""
    g_all, g_near = sums
    u, lv, u_f, lv_f, lref = peaks
    n_near, n = counts
    block = np.full((len(alphas), len(epss)), np.nan)
    for i, a in enumerate(alphas):
        if a >= 0:
            z_top = np.max(-b * u_f - a * (lv_f - lref[i]), axis=1)
        else:
            z_top = np.max(-b * u - a * (lv - lref[i]), axis=1)
        top = np.exp(z_top)
        if not np.all(top > 1e-200):
            continue
        ga, gn = g_all[:, i] / top, g_near[:, i] / top
        with np.errstate(divide="ignore", invalid="ignore"):
            for k, e in enumerate(epss):
                block[i, k] = np.mean(
                    np.log(n_near * e + (1 - e) * gn) - np.log(n * e + (1 - e) * ga)
                )
    return block


def _blend(z_k: np.ndarray, z_m: np.ndarray, w: float, scale: float) -> np.ndarray:
    """``scale ((1 - w) z_k + w z_m)``, each term relative to its row's best (finite)."""
    out = (scale * (1.0 - w)) * (z_k - z_k.max(axis=1, keepdims=True))
    if w > 0:
        out += (scale * w) * (z_m - z_m.max(axis=1, keepdims=True))
    return out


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
