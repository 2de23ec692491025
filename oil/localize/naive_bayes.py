"""Naive-Bayes localizers over per-space fingerprints (thesis §2.3.2, §4.2).

* ``strength``  — Eq. 2.4: ``argmax_l prod_{i in M} p(s_i | l)`` over the heard APs ``M``;
* ``detection`` — Eq. 4.2: ``argmax_l prod_i p(J_i=1|l)^J_i (1 - p(J_i=1|l))^(1-J_i)``;
* ``hybrid``    — Eq. 4.3: ``prod_i {p(J_i=1|l) p(s_i|1,l)}^J_i {1 - p(J_i=1|l)}^(alpha (1-J_i))``.

Every term is a log look-up. A scan is scored by gathering, for its heard APs, the rows of
the (space, AP) pairs that exist (CSR by AP) and summing them per space with one
``bincount``; pairs that do not exist contribute the m-estimate's N = 0 value (uniform
strength pmf, prior detection probability), which is folded into per-space constants.
No Python loop runs over spaces. Only spaces sharing at least one heard AP are candidates.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np

from oil.fingerprint.database import FingerprintArrays, FingerprintDB
from oil.fingerprint.estimators import EstimatorConfig, RSSIGrid, detection_probability, log_pmf
from oil.localize.kernels import key_sums, row_sums
from oil.localize.uncertainty import RadiusModel, default_radius_model

Features = Literal["strength", "detection", "hybrid"]
FEATURES: tuple[str, ...] = ("strength", "detection", "hybrid")

#: Default evidence threshold (nats per heard, fingerprinted AP above a uniform pmf) under
#: which a scan is "unknown", for the thesis's estimator (KDE 4 dB, Phi = number of bins).
#: Calibrated on UJIIndoorLoc (docs/localization.md): about the 1st percentile of held-out
#: in-coverage scans on the user, phone and time splits (so >= 99 % of them are accepted);
#: it rejects 25-45 % of scans from a building that was not fingerprinted.
DEFAULT_MIN_EVIDENCE = 0.15


@dataclass(frozen=True, eq=False)
class Localization:
    """The result of localizing one scan ("no match" is a result with a reason).

    ``space_ids``/``posterior`` list the candidate spaces by decreasing posterior (which
    sums to 1); ``position`` is the posterior-weighted centroid of the ``top_k`` spaces that
    have a position. ``unknown`` is set, with a ``reason``, when no fingerprinted AP is heard
    (``"no_fingerprinted_ap"``) or the evidence is below the threshold (``"weak_evidence"``);
    the posterior is still reported in the latter case.

    Parameters
    ----------
    space_ids : tuple of str
        The candidate spaces, by decreasing posterior.
    posterior : numpy.ndarray
        Their posterior probabilities (summing to 1).
    best : str or None
        The most probable space (None when nothing could be ranked).
    top_k : tuple of (str, float)
        The ``k`` most probable ``(space, posterior)``.
    position : tuple of float or None
        The posterior-weighted centroid of the ``top_k`` spaces with a position (m).
    unknown : bool
        No space is named (see ``reason``).
    reason : str or None
        ``"no_fingerprinted_ap"``, ``"weak_evidence"`` or None.
    evidence : float
        The best space's log-likelihood ratio against a uniform pmf, in nats per heard,
        fingerprinted AP (``unknown`` below the localizer's threshold).
    n_known_aps : int
        How many of the scan's APs are in the fingerprints.
    building, floor : str or None, default=None
        The chosen building and floor.
    building_probability, floor_probability : float or None, default=None
        Their posterior mass (hierarchical decisions), if computed.
    spread : float or None, default=None
        Posterior-weighted RMS distance (m) of the ``top_k`` centroids from ``position``.
    disagreement : float or None, default=None
        Distance (m) between two blended position estimates, if there were two.
    similarity : float or None, default=None
        Cosine similarity to the most similar reference scan, where those are kept.
    radius_model : RadiusModel or None, default=None
        The model behind :meth:`radius` (None: the default for this kind of result).

    Examples
    --------
    >>> from oil.fingerprint import FingerprintDB
    >>> from oil.localize import HierarchicalLocalizer
    >>> db = FingerprintDB()
    >>> for space, x, r in (("kitchen", 0.0, -50), ("office", 10.0, -85)):
    ...     db.add_scans(space, [{"aa": r, "bb": -130 - r}] * 5)
    ...     db.set_space_info(space, position=(x, 0.0), building="B", floor="1")
    >>> res = HierarchicalLocalizer().fit(db).localize({"aa": -52, "bb": -79})
    >>> res.best, res.floor, 0 < res.radius(0.68) < res.radius(0.95)
    ('kitchen', '1', True)
    """

    space_ids: tuple[str, ...]
    posterior: np.ndarray
    best: str | None
    top_k: tuple[tuple[str, float], ...]
    position: tuple[float, float] | None
    unknown: bool
    reason: str | None
    evidence: float
    n_known_aps: int
    building: str | None = None
    floor: str | None = None
    #: Posterior mass of the chosen building / floor (hierarchical decisions), if computed.
    building_probability: float | None = None
    floor_probability: float | None = None
    #: Posterior-weighted RMS distance (m) of the ``top_k`` space centroids from
    #: ``position`` (beyond the thesis): the spread behind :meth:`radius`.
    spread: float | None = None
    #: Distance (m) between the two position estimates that ``position`` blends (the
    #: naive-Bayes centroid and, e.g., a k-NN position), or None if there was one estimate.
    disagreement: float | None = None
    #: Cosine similarity of the scan to its most similar reference scan (where reference
    #: scans are kept, :class:`~oil.localize.hybrid.HybridLocalizer`), else None.
    similarity: float | None = None
    #: The model behind :meth:`radius` (None: the default for this kind of result,
    #: :func:`~oil.localize.uncertainty.default_radius_model`).
    radius_model: RadiusModel | None = None

    def radius(self, level: float = 0.68) -> float | None:
        """Uncertainty radius (m) around ``position`` meant to hold the true position with
        probability ``level`` (0.68 or 0.95 for the default models): a quantile regression
        on the spread, floor mass, evidence and, with reference scans, the k-NN agreement
        (:mod:`oil.localize.uncertainty`; coverage per split in docs/localization.md).
        None without a position."""
        if self.spread is None or self.position is None:
            return None
        model = self.radius_model or default_radius_model(self)
        return model.radius(self, level)

    def probability(self, space_id: str) -> float:
        """Posterior probability of ``space_id`` (0 for a non-candidate)."""
        try:
            return float(self.posterior[self.space_ids.index(space_id)])
        except ValueError:
            return 0.0


def _localization(**fields: object) -> Localization:
    """A :class:`Localization` from every one of its fields, set directly (the frozen
    dataclass's ``__init__`` sets each field with ``object.__setattr__``: a tenth of a
    localize's cost for a result of small fields)."""
    out = object.__new__(Localization)
    out.__dict__.update(fields)
    return out


def _unknown(reason: str, n_known: int) -> Localization:
    return Localization((), np.zeros(0), None, (), None, True, reason, float("-inf"), n_known)


class NaiveBayesLocalizer:
    """Naive-Bayes localizer (Eqs. 2.4, 4.2, 4.3) with a uniform or given prior.

    Parameters
    ----------
    features : {"strength", "detection", "hybrid"}, default="strength"
        Which decision rule: Eq. 2.4, Eq. 4.2 or Eq. 4.3.
    alpha : float, default=1.0
        Discount of negative evidence in Eq. 4.3 (the thesis set alpha = 1).
    estimator : EstimatorConfig, default=EstimatorConfig()
        How count rows become pmfs (KDE, 4 dB, m-estimate weight = number of bins).
    detection_weight, detection_prior : float, default=1.0, 0.5
        m-estimate (Eq. 2.5) of the Bernoulli detection probabilities.
    top_k : int, default=3
        How many spaces form ``top_k`` and the position centroid.
    temperature : float, default=1.0
        The posterior is ``softmax(log-likelihood / temperature + log prior)``; naive Bayes
        is over-confident, and a temperature > 1 spreads the centroid weights.
    min_evidence : float, default=DEFAULT_MIN_EVIDENCE
        Threshold on the best space's mean strength log-likelihood ratio per heard,
        fingerprinted AP (against the uniform pmf); below it the result is ``unknown``.
    rssi_offsets : tuple of float, default=(0.0,)
        Beyond the thesis: the strength term of each space is the maximum over these global
        offsets (dB) added to the scan, a per-scan self-calibration against an unknown
        device's RSSI offset. ``(0.0,)`` is the thesis's model.
    radius_model : RadiusModel, optional
        Behind :meth:`Localization.radius` (default: the shipped models,
        :func:`~oil.localize.uncertainty.default_radius_model`).

    Examples
    --------
    >>> from oil.fingerprint import FingerprintDB
    >>> db = FingerprintDB()
    >>> db.add_scans("kitchen", [{"aa": -50, "bb": -80}] * 5)
    >>> db.add_scans("office", [{"aa": -85, "bb": -45}] * 5)
    >>> r = NaiveBayesLocalizer().fit(db).localize({"aa": -52, "bb": -79})
    >>> r.best, r.unknown, r.probability("kitchen") > r.probability("office")
    ('kitchen', False, True)
    """

    def __init__(
        self,
        features: Features = "strength",
        *,
        alpha: float = 1.0,
        estimator: EstimatorConfig | None = None,
        detection_weight: float = 1.0,
        detection_prior: float = 0.5,
        top_k: int = 3,
        temperature: float = 1.0,
        min_evidence: float = DEFAULT_MIN_EVIDENCE,
        rssi_offsets: tuple[float, ...] = (0.0,),
        radius_model: RadiusModel | None = None,
    ) -> None:
        self.features = features
        self.alpha = alpha
        self.estimator = estimator
        self.detection_weight = detection_weight
        self.detection_prior = detection_prior
        self.top_k = top_k
        self.temperature = temperature
        self.min_evidence = min_evidence
        self.rssi_offsets = rssi_offsets
        self.radius_model = radius_model

    # -- fitting -------------------------------------------------------------------------
    def fit(self, fingerprints: FingerprintDB | FingerprintArrays) -> NaiveBayesLocalizer:
        """Compile the look-up tables from a database (or its arrays)."""
        if self.features not in FEATURES:
            raise ValueError(f"unknown features {self.features!r}; valid: {', '.join(FEATURES)}")
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"alpha must be in [0, 1], got {self.alpha}")
        if self.top_k < 1 or self.temperature <= 0:
            raise ValueError("top_k must be >= 1 and temperature > 0")
        arr = fingerprints.to_arrays() if isinstance(fingerprints, FingerprintDB) else fingerprints
        est = self.estimator or EstimatorConfig(grid=arr.grid)
        if est.grid != arr.grid:
            raise ValueError(f"estimator grid {est.grid} differs from the fingerprints' {arr.grid}")
        self.arrays_ = arr
        self.grid_: RSSIGrid = arr.grid
        self.ap_index_ = {a: j for j, a in enumerate(arr.ap_ids)}
        self.space_id_array_ = np.array(list(arr.space_ids), dtype=object)
        self.positions_ = np.asarray(arr.positions, dtype=float)
        self.position_list_ = [(float(x), float(y)) for x, y in self.positions_.reshape(-1, 2)]
        nb = arr.grid.n_bins
        self.log_uniform_ = float(-np.log(nb))
        # Strength (Eq. 2.4 with Eq. 2.5): pair table minus the N = 0 (uniform) value.
        self.strength_delta_ = (log_pmf(arr.counts, est) - self.log_uniform_).astype(np.float32)
        # Flat view for 1-D gathers (``take`` of ``pair * n_bins + bin``: much cheaper than a
        # 2-D fancy index), the pair -> space map as intp for ``bincount``.
        # Flat, AP-block-transposed copy for 1-D gathers: AP a's pairs (ptr[a] .. ptr[a+1],
        # L_a of them) hold their bin-b values contiguously at ptr[a] * n_bins + b * L_a + i,
        # so a heard AP's look-ups at one bin are one contiguous run (cache friendly; a 2-D
        # fancy index over (pair, bin) rows touches one cache line per pair).
        self.pair_space_ = np.ascontiguousarray(arr.pair_space, dtype=np.intp)
        self.ap_ptr_ = np.ascontiguousarray(arr.ap_ptr, dtype=np.intp)
        ap_len = np.diff(self.ap_ptr_)
        pair_ap = np.repeat(np.arange(ap_len.size), ap_len)
        within = np.arange(pair_ap.size) - self.ap_ptr_[pair_ap]
        dest = (self.ap_ptr_[pair_ap] * nb + within)[:, None] + np.arange(nb)[None, :] * ap_len[
            pair_ap
        ][:, None]
        self.strength_flat_ = np.empty(self.strength_delta_.size, dtype=np.float32)
        self.strength_flat_[dest.ravel()] = self.strength_delta_.ravel()
        self.grid_lo_, self.n_bins_ = int(arr.grid.lo), int(nb)
        # Detection (Eqs. 4.2-4.3): p(J=1|l) per pair, and p0 for spaces that never heard an AP.
        n_sp = arr.n_scans.astype(float)
        p = detection_probability(
            arr.n_detected,
            n_sp[arr.pair_space],
            weight=self.detection_weight,
            prior=self.detection_prior,
        )
        p0 = detection_probability(
            np.zeros_like(n_sp), n_sp, weight=self.detection_weight, prior=self.detection_prior
        )
        a = self.alpha if self.features == "hybrid" else 1.0
        h_pair = np.log(p) - a * np.log1p(-p)  # a heard AP's term, absence folded into l1m
        self.h0_ = np.log(p0) - a * np.log1p(-p0)
        self.det_delta_ = (h_pair - self.h0_[arr.pair_space]).astype(np.float32)
        n_obs = np.bincount(arr.pair_space, minlength=arr.n_spaces)
        l1m = np.bincount(arr.pair_space, weights=np.log1p(-p), minlength=arr.n_spaces)
        self.l1m_ = a * (l1m + (arr.n_aps - n_obs) * np.log1p(-p0))
        self.n_scans_ = arr.n_scans
        self.offsets_ = np.asarray(self.rssi_offsets, dtype=float).ravel()
        if self.offsets_.size == 0:
            raise ValueError("rssi_offsets must hold at least one offset (0.0 for none)")
        self._compile_views()
        return self

    def _compile_views(self) -> None:
        """Per-AP views of the pair arrays, so that a scan's pairs are gathered by
        concatenating its heard APs' contiguous runs (a copy, no index arithmetic). Each
        AP's run is one (3, L) int64 block: the pairs' spaces, their flat positions in the
        strength table less the bin term (``pair + ptr[a] * (n_bins - 1)``, see
        :meth:`_candidate_terms`) and the bits of their detection terms as float64 (the
        float32 table's values, exactly, so ``bincount`` needs no cast): one concatenation
        gathers the three."""
        ptr = self.ap_ptr_.tolist()
        self.ap_len_ = np.diff(self.ap_ptr_)
        n, run = self.pair_space_.size, self.ap_len_
        ap_of = np.arange(run.size).repeat(run)
        at = self.ap_ptr_[:-1].repeat(run) * 2 + np.arange(n)  # 3 p_a + (i - p_a)
        packed = np.empty(3 * n, dtype=np.int64)
        packed[at] = self.pair_space_
        packed[at + run[ap_of]] = np.arange(n) + self.ap_ptr_[ap_of] * (self.n_bins_ - 1)
        packed.view(np.float64)[at + 2 * run[ap_of]] = self.det_delta_.astype(np.float64)
        runs = zip(ptr[:-1], ptr[1:], strict=True)
        self.pair_views_ = [packed[3 * a : 3 * b].reshape(3, -1) for a, b in runs]

    def _check_fitted(self) -> None:
        if not hasattr(self, "arrays_"):
            raise RuntimeError("NaiveBayesLocalizer is not fitted; call fit(db) first")

    # -- scoring -------------------------------------------------------------------------
    def _bins(self, x: np.ndarray) -> np.ndarray:
        """:meth:`RSSIGrid.index` (round to the nearest dB, clip to the grid), with ufuncs.
        Clipped before the cast: a level beyond an integer (1e300, a driver's garbage) was
        cast to an arbitrary bin, not to the grid's end."""
        lo = self.grid_lo_
        r = np.rint(np.clip(x, lo, lo + self.n_bins_ - 1)).astype(np.intp)
        r -= lo
        return r

    def log_likelihoods(
        self, cols: np.ndarray, rssi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-space log-likelihood of a scan given as AP column indices and dBm values.

        Returns ``(loglik, strength_loglik_ratio, shared)``: the chosen model's
        log-likelihood (up to a constant common to all spaces), the strength log-likelihood
        ratio against the uniform pmf, and how many heard APs each space has fingerprinted.
        """
        self._check_fitted()
        cols = np.asarray(cols, dtype=np.intp)
        n = self.arrays_.n_spaces
        shared = np.zeros(n, dtype=np.intp)
        s_llr = np.zeros(n)
        ll = np.zeros(n) if self.features == "strength" else len(cols) * self.h0_ + self.l1m_
        if cols.size:
            cand, spc, c_ll, c_s = self._candidate_terms(cols, np.asarray(rssi, dtype=float))
            shared[cand] = np.bincount(spc, minlength=cand.size)
            s_llr[cand] = c_s
            ll[cand] = c_ll
        return ll, s_llr, shared

    def _candidate_terms(
        self, cols: np.ndarray, rssi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`log_likelihoods` over the candidates only (the spaces sharing a heard AP):
        ``(cand, pair_candidate, loglik, strength_loglik_ratio)``, ``pair_candidate`` the
        candidate (position in ``cand``) of each gathered pair. ``cols`` (intp) non-empty.

        The heard APs' pairs are their contiguous runs (:meth:`_compile_views`), summed per
        candidate in pair order (:func:`~oil.localize.kernels.row_sums`, each device offset's
        strength terms and the detection terms): the same sums, in the same order, as one
        ``bincount`` per offset over all spaces."""
        cl = cols.tolist()
        pv = self.pair_views_
        x = np.concatenate([pv[a] for a in cl], axis=1)  # (3, pairs): see _compile_views
        sp = x[0]
        mark = np.zeros(self.arrays_.n_spaces, dtype=np.intp)
        mark[sp] = 1
        cand = mark.nonzero()[0]
        np.cumsum(mark, out=mark)
        spc = mark.take(sp)
        spc -= 1
        nc, offs = cand.size, self.offsets_
        lengths = self.ap_len_.take(cols)
        # flat position of (pair, bin) = pair + ptr[a] * (n_bins - 1) + bin * L_a (see fit),
        # offset-major (n_offsets, n_pairs): broadcasts and reductions along the long axis
        b = self._bins(offs[:, None] + rssi[None, :])
        b *= lengths
        flat = b.repeat(lengths, axis=1)
        flat += x[1]
        vals = self.strength_flat_.take(flat)  # (n_offsets, n_pairs), float32
        if offs.size == 1:  # (one call: fewer than row_sums's for one row)
            s_llr = np.bincount(spc, weights=vals[0], minlength=nc)
        else:  # per-candidate max over the device offsets (max is exact: order-free)
            s_llr = np.maximum.reduce(row_sums(spc, vals, nc))
        if self.features == "strength":
            return cand, spc, s_llr, s_llr
        det = len(cl) * self.h0_.take(cand)
        det += self.l1m_.take(cand)  # (same operation order as l1m_ + m * h0_ + sum)
        det += key_sums(spc, x[2].view(np.float64), nc)
        if self.features == "hybrid":
            det += s_llr
        return cand, spc, det, s_llr

    def encode(self, scan: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """``(cols, rssi)`` of the scan's fingerprinted APs (others and NaN readings ignored)."""
        self._check_fitted()
        index = self.ap_index_
        isfinite = math.isfinite  # (a Python float test: np.isfinite per reading is slow)
        pairs = [(j, v) for a, v in scan.items() if (j := index.get(a)) is not None]
        pairs = [(j, v) for j, v in pairs if isfinite(v)]
        if not pairs:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        cols, vals = zip(*pairs, strict=True)
        return np.array(cols, dtype=np.int64), np.array(vals, dtype=float)

    def prior_vector(self, prior: Mapping[str, float] | np.ndarray | None) -> np.ndarray | None:
        """A prior over all fitted spaces as an array (a mapping's missing spaces get 0)."""
        if prior is None:
            return None
        if isinstance(prior, Mapping):
            vec = np.zeros(self.arrays_.n_spaces)
            index = {s: i for i, s in enumerate(self.arrays_.space_ids)}
            for s, v in prior.items():
                if s in index:
                    vec[index[s]] = v
            return vec
        vec = np.asarray(prior, dtype=float)
        if vec.shape != (self.arrays_.n_spaces,):
            raise ValueError(f"prior must have one entry per space ({self.arrays_.n_spaces})")
        return vec

    def floor_prior(self, building: str | None = None, floor: str | None = None) -> np.ndarray:
        """A uniform prior over the spaces of a known building and/or floor."""
        self._check_fitted()
        arr = self.arrays_
        ok = np.ones(arr.n_spaces, dtype=bool)
        if building is not None:
            ok &= np.array([b == str(building) for b in arr.buildings])
        if floor is not None:
            ok &= np.array([f == str(floor) for f in arr.floors])
        return ok / max(int(ok.sum()), 1)

    def localize(
        self, scan: Mapping[str, float], *, prior: Mapping[str, float] | np.ndarray | None = None
    ) -> Localization:
        """Localize one scan ``{ap_id: dBm}``."""
        cols, rssi = self.encode(scan)
        return self.localize_indexed(cols, rssi, prior=self.prior_vector(prior))

    def localize_indexed(
        self, cols: np.ndarray, rssi: np.ndarray, *, prior: np.ndarray | None = None
    ) -> Localization:
        """Localize a scan given as fitted-AP column indices and dBm values."""
        scored = self._scored(cols, rssi, prior, None)
        if isinstance(scored, Localization):
            return scored
        cand, score, s_llr = scored
        return self._result(cand, score, s_llr, len(cols))

    def scored_candidates(
        self,
        cols: np.ndarray,
        rssi: np.ndarray,
        *,
        prior: np.ndarray | None = None,
        temperature: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | Localization:
        """The spaces sharing an AP with the scan, their tempered log-scores (Eq. 2.4 / 4.2 /
        4.3, plus the log prior) and the strength log-likelihood ratios of all spaces — or
        an "unknown" result when no fingerprinted AP is heard or the prior excludes every
        candidate."""
        scored = self._scored(cols, rssi, prior, temperature)
        if isinstance(scored, Localization):
            return scored
        cand, score, c_s = scored
        s_llr = np.zeros(self.arrays_.n_spaces)
        s_llr[cand] = c_s
        return cand, score, s_llr

    def _scored(
        self,
        cols: np.ndarray,
        rssi: np.ndarray,
        prior: np.ndarray | None,
        temperature: float | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | Localization:
        """:meth:`scored_candidates` with the strength ratios of the candidates only
        (aligned with them, as :meth:`_result` takes them)."""
        self._check_fitted()
        cols = np.asarray(cols, dtype=np.intp)
        if cols.size == 0:
            return _unknown("no_fingerprinted_ap", 0)
        cand, _, ll, s_llr = self._candidate_terms(cols, np.asarray(rssi, dtype=float))
        score = ll / (self.temperature if temperature is None else temperature)
        if prior is not None:
            with np.errstate(divide="ignore"):
                score = score + np.log(prior[cand])
            keep = np.isfinite(score)
            if not keep.any():
                return _unknown("prior_excludes_candidates", len(cols))
            cand, score, s_llr = cand[keep], score[keep], s_llr[keep]
        return cand, score, s_llr

    def _result(
        self,
        cand: np.ndarray,
        score: np.ndarray,
        s_llr: np.ndarray,
        m: int,
        *,
        building_probability: float | None = None,
        floor_probability: float | None = None,
        other_position: tuple[float, float] | None = None,
        blend: float = 1.0,
        similarity: float | None = None,
    ) -> Localization:
        """The result over candidates ``cand`` (``s_llr``: their strength ratios, aligned);
        with ``other_position`` (e.g. a k-NN estimate) the position is ``blend`` * the
        centroid + (1 - ``blend``) * ``other_position``."""
        arr = self.arrays_
        order = (-score).argsort(kind="stable")
        cand, score = cand.take(order), score.take(order)
        post = np.exp(score - score[0])
        post /= np.add.reduce(post)
        best = int(cand[0])
        evidence = float(s_llr[order[0]]) / m
        k = min(self.top_k, cand.size)
        sids = self.space_id_array_.take(cand).tolist()
        top_p = post[:k].tolist()
        position, spread = self._centroid(cand[:k].tolist(), top_p)
        disagreement = None
        if other_position is not None:
            if position is None:
                position = other_position
            else:
                disagreement = math.hypot(
                    position[0] - other_position[0], position[1] - other_position[1]
                )
                a = blend
                position = (
                    a * position[0] + (1 - a) * other_position[0],
                    a * position[1] + (1 - a) * other_position[1],
                )
        weak = evidence < self.min_evidence
        return _localization(
            space_ids=tuple(sids),
            posterior=post,
            best=arr.space_ids[best],
            top_k=tuple(zip(sids[:k], top_p, strict=True)),
            position=position,
            unknown=weak,
            reason="weak_evidence" if weak else None,
            evidence=evidence,
            n_known_aps=m,
            building=arr.buildings[best],
            floor=arr.floors[best],
            building_probability=building_probability,
            floor_probability=floor_probability,
            spread=spread,
            disagreement=disagreement,
            similarity=similarity,
            radius_model=getattr(self, "radius_model", None),
        )

    def _centroid(
        self, spaces: list[int], weights: list[float]
    ) -> tuple[tuple[float, float] | None, float | None]:
        """Weighted centroid of the located ``spaces`` (a half-located space is unlocated)
        and the weighted RMS distance of their positions from it (None, None if none is
        located). A handful of spaces: plain floats, no array overhead."""
        pts = [(*self.position_list_[s], w) for s, w in zip(spaces, weights, strict=True)]
        pts = [(x, y, w) for x, y, w in pts if not (math.isnan(x) or math.isnan(y))]
        if not pts:
            return None, None
        wsum = sx = sy = 0.0
        for x, y, w in pts:
            wsum += w
            sx += w * x
            sy += w * y
        cx, cy = sx / wsum, sy / wsum
        d2 = 0.0
        for x, y, w in pts:
            d2 += w * ((x - cx) ** 2 + (y - cy) ** 2)
        return (cx, cy), math.sqrt(d2 / wsum)
