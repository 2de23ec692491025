"""The mall evaluation (issue 13 §5b): real traces, WiFi and motion, five folds per floor.

Protocol, per floor: the traces are split into ``folds`` folds (by trace, seeded); for each
fold, every floor's cell fingerprints (:mod:`oil.fingerprint.cells`) are learned from that
floor's *training* traces (each scan placed by its walk's waypoints interpolated at the time
its APs were heard), and so are the PDR stride and the building's heading offset
(:func:`oil.motion.pdr.fit_pdr`) and the WiFi temperature (fitted on one half of the training
walks against fingerprints of the other half). Each test trace is then localized from its own
IMU and WiFi only:

1. the floor, from the WiFi of the whole walk against every floor's fingerprints;
2. on that floor's route-network cells, an HMM with step-displacement transitions
   (:mod:`oil.matching.pdr_model`) and WiFi emissions (:mod:`oil.matching.wifi`) over time
   bins of ``bin_s`` seconds (with ``dedup``, each distinct reading enters once: a scan's
   readings an earlier scan already reported are left out of its emission), decoded by
   :mod:`oil.matching.decode`: the smoothed estimate is the forward-backward posterior
   mean, the online one the forward (causal) posterior mean of the bin in progress;
3. the WiFi-only baseline: each scan's posterior-mean position from the same fingerprints,
   interpolated between scans (smoothed) or held since the last scan (online).

Errors are measured at the test trace's waypoints (positions there interpolated from the
estimate). No step uses the test trace's waypoints or the training waypoints as states.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from oil.eval.mall_data import MallTrace, iter_mall_traces, mall_floors
from oil.fingerprint.cells import (
    CellFingerprints,
    PlacedScans,
    RouteCells,
    area_cells,
    fit_cell_fingerprints,
    place_scans,
    positions_at,
    route_cells,
    survey_path,
)
from oil.floorplan.model import Building, Floor
from oil.matching.decode import forward, forward_backward, viterbi
from oil.matching.emission import (
    SUPPORT_ALPHAS,
    SUPPORT_KAPPAS,
    EmissionParams,
    HeldOutHalf,
    fit_ap_noise,
    fit_noise_emission,
    held_out_half,
    swapped_half,
)
from oil.matching.magnetic import (
    FEATURES,
    MagFingerprints,
    binned_features,
    fit_mag_fingerprints,
    mag_emission,
    remove_running_mean,
    world_features,
    world_field,
)
from oil.matching.pdr_model import CellMotionModel, DisplacementParams
from oil.matching.wifi import CellWiFiModel, ScanMixture, floor_scores
from oil.motion.pdr import (
    PDRParams,
    StepTrack,
    binned_displacement,
    fit_pdr,
    heading_at,
    step_track,
    step_vectors,
)
from oil.routes.network import RouteNetwork


@dataclass(frozen=True, slots=True)
class MallConfig:
    """Everything the mall matcher and its evaluation are tuned by.

    Parameters
    ----------
    cells : {"area", "route"}
        ``"area"``: a walkable grid around the route network; ``"route"``: along its edges.
    spacing : float
        Grid step or cell length along route edges (m).
    area_radius : float
        ``"area"`` cells lie within this distance (m) of a route edge.
    bandwidth : float
        The fingerprint kernel (m).
    prior_weight : float
        m-estimate weight of the floor's mean scan in each cell's fingerprint.
    spatial_prior : {"floor_mean", "path_loss"}
        What a cell's fingerprint is shrunk towards: the floor's mean scan, or each AP's
        log-distance model (thesis Eq. 2.1) fitted to the kernel means
        (:mod:`oil.fingerprint.path_loss`; fourteenth round of docs/mall.md).
    path_loss_prior_weight : float
        The m-estimate's weight with ``spatial_prior="path_loss"`` (instead of
        ``prior_weight``).
    max_age : float
        Readings older than this (s) at scan time are dropped.
    bin_s : float
        The HMM's time step (s).
    local_radius : float or None
        A posterior's point estimate is its mean over the cells within this radius (m) of
        its mode (a multimodal posterior's mean can fall between the modes); None: the mean.
    min_readings : int
        APs heard fewer times in training are dropped.
    wifi_scale : float
        Factor on the fitted WiFi inverse temperature in the fused HMM (consecutive scans
        share cached readings: they are not independent evidence).
    displacement : DisplacementParams
        The step-displacement transitions' noise and reach.
    pdr : PDRParams
        Step detection and stride (refitted per fold).
    dedup : bool
        Enter each distinct reading (BSSID, last_seen) once (default off): in the test
        walks' emissions (and the held-out scans the WiFi temperature is fitted on), a
        reading an earlier scan already reported counts neither as heard nor as missing,
        and a scan's time is the median last_seen of its new readings.
    survey_pdr : bool
        Place the training scans along each survey walk's own steps fitted through its
        waypoints (:func:`oil.fingerprint.cells.survey_path`) instead of straight lines.
    reading_times : bool
        Place each training reading where it was heard (its own ``last_seen`` along the
        survey path), a scan's "not heard" zeros at its median heard time
        (:func:`oil.fingerprint.cells.place_scans` with each reading's time; twelfth
        round of docs/mall.md). Default off: the whole scan at its median heard time.
    survey_max_age : float or None
        The training scans keep readings at most this old (s; None: ``max_age``, which
        the test walks' scans keep).
    reading_bins : bool
        The test side of ``reading_times``: in the HMM, each heard reading's part of its
        scan's kernel-mean log-likelihood enters at the bin of its own heard time, the rest
        (the "not heard" terms, the outlier floor) at the scan's
        (:meth:`oil.matching.wifi.CellWiFiModel.reading_shift`). Default off.
    point : {"local_mean", "median", "map"}
        A posterior's point estimate: the mean within ``local_radius`` of its mode, its
        spatial median (the point of least expected distance, :func:`spatial_median`) or
        its most likely cell.
    ends_pdr : bool
        At times before the first state or after the last (the walk's ends), move the
        smoothed estimate on by the steps taken in between instead of holding it.
    adaptive_k : int or None
        Fingerprints: a cell's kernel bandwidth is at least the distance to its
        ``adaptive_k``-th nearest training scan (``fit_cell_fingerprints(adaptive_k=...)``);
        None: ``bandwidth`` everywhere.
    wifi_support : bool
        The WiFi emission's support variance (:class:`oil.matching.wifi.CellWiFiModel`
        ``kappa``, ``alpha``): a cell's variance grows as its survey support (kernel
        weight) falls, ``kappa`` of ``wifi_support_kappas`` and ``alpha`` of
        ``wifi_support_alphas`` fitted with the temperature on the held-out half (default
        on since the seventh round of docs/mall.md).
    wifi_support_kappas, wifi_support_alphas : tuple of float
        The grids of ``kappa`` and ``alpha`` tried by ``wifi_support``.
    wifi_support_joint_eps : bool
        ``wifi_support`` fits the outlier floor ``eps`` jointly with ``kappa``, ``alpha``
        and the temperature instead of keeping the plain emission's (tenth round of
        docs/mall.md; off).
    wifi_mixture : bool
        The WiFi emission as a mixture over the survey scans
        (:class:`oil.matching.wifi.ScanMixture`: each cell's likelihood the kernel-weighted
        mean of the survey scans' Gaussians, plus the floor mean's ``prior_weight``)
        instead of the distance to each cell's kernel mean; its ``beta`` and ``eps`` fitted
        on the held-out half (:meth:`~oil.matching.wifi.CellWiFiModel.fit_mixture`).
        Floor identification and the WiFi-only baseline stay on the kernel means.
    wifi_mixture_headings : tuple of float
        The von Mises concentrations on the heading difference between a scan and each
        survey scan tried by the mixture's fit (0: the plain mixture).
    wifi_mixture_bandwidth : float or None
        The mixture's position kernel (m; None: ``bandwidth``). The mixture is no sharper
        in space than this kernel (:meth:`~oil.matching.wifi.ScanMixture.from_survey`).
    wifi_blend : bool
        The WiFi emission as a log-linear blend of the kernel-mean emission (as
        ``wifi_support`` sets it) and the mixture over the survey scans (its kernel
        ``wifi_mixture_bandwidth``, its own beta), ``log p = s ((1 - w) log p_kernel +
        w log p_mixture)``, ``w`` of ``wifi_blend_weights``, ``s`` of ``wifi_blend_scales``
        and ``eps`` fitted per floor on the held-out half
        (:meth:`~oil.matching.wifi.CellWiFiModel.fit_blend`); a floor where no blend
        scores better keeps the kernel-mean emission (``w = 0``). Default off (ninth round
        of docs/mall.md).
    wifi_blend_weights, wifi_blend_scales : tuple of float
        The grids of the mixture's weight ``w`` and of the factor ``s`` on both
        log-likelihoods. The kernel-mean emission as fitted (``w = 0``, ``s = 1``, its
        ``eps``) is always a candidate; a 0 in the weights adds it with every ``s`` and
        ``eps`` of the grid (the kernel-mean emission refitted without the mixture: a
        control for what the blend's own ``s`` and ``eps`` bring).
    wifi_ap_noise : {"none", "ap", "ap_level"}
        Per-access-point noise (docs/mall.md, "per-access-point noise"; default off):
        the WiFi distance weighs each AP (``"ap_level"``: and each reading's level, not
        heard / weak / strong) by its pooled over its own residual variance
        (:func:`oil.matching.emission.fit_ap_noise`, from the kernel mean's residuals on
        the swapped held-out half), kept per floor only if it scores better on the
        held-out half (:func:`oil.matching.emission.fit_noise_emission`).
    wifi_ap_noise_m : float
        The m-estimate's weight (readings) of the pooled variance in each AP's.
    wifi_ap_noise_powers : tuple of float
        The powers of the weights tried (0.5: their square roots, a tempered weighting).
    wifi_ap_noise_expected : float
        A cell expecting an AP above this (``rssi + 100``) counts a scan not hearing it.
    wifi_ap_noise_drop : float or None
        Leave out an AP whose residual variance is at least this times its variance about
        the floor's mean scan (no spatial information); None: keep every AP.
    wifi_ap_noise_fixed_support : bool
        With the weights, keep the plain fit's ``kappa`` and ``alpha`` (refit only the
        temperature and ``eps``).
    heading_window : float
        A scan's walking heading: the circular mean of its walk's step headings within
        this many seconds before it (:func:`oil.motion.pdr.heading_at`).
    magnetic : bool
        Add the magnetometer's emission (:mod:`oil.matching.magnetic`): per bin, the
        world-frame field's ``mag_features`` against per-cell fingerprints of the
        training walks' field (default off).
    mag_features : tuple of str
        Any of ``"norm"``, ``"vertical"``, ``"horizontal"`` (µT).
    mag_weight, mag_noise, mag_eps : float
        Factor on the magnetic log emission, the device noise (µT) added in quadrature to
        each cell's spread, and the outlier floor.
    mag_bandwidth, mag_prior_weight : float
        The magnetic fingerprints' kernel (m) and m-estimate weight (in 1 s samples).
    mag_offset : {"none", "running", "em"}
        The test walk's features as measured; with the walk's own offset removed
        causally (minus the running mean of its bins so far, plus the floor's mean); or
        minus an offset estimated in one EM step (a first decode with the noise widened
        by ``mag_offset_sd``; causal for the online estimate).
    mag_offset_sd : float
        The prior spread (µT) of a walk's offset for ``"em"``.
    mag_calibrate : int
        Rounds of removing each training walk's mean residual against the fingerprints
        before the final fit (a per-walk offset of the survey phone); 0: none.
    mag_weight_fit : bool
        Learn ``mag_weight`` per floor from the training walks (:func:`fit_mag_weight`:
        fingerprints of one half, the other half's walks decoded with each weight of
        ``mag_weight_grid``, the least mean error at their waypoints wins) instead of
        the fixed ``mag_weight``.
    mag_weight_grid : tuple of float
        The weights tried by ``mag_weight_fit`` (0: the field unused on that floor).
    mag_fit_walks : int
        At most this many held-out walks a floor decoded by ``mag_weight_fit``.
    mag_fit_swap : bool
        ``mag_weight_fit`` also with the halves' roles swapped (twice the walks), the
        two halves' mean errors averaged.
    walk_pdr : {"none", "em", "soft_em", "bank"}
        Per-walk calibration of the test walk's stride and heading, a complex gain ``g``
        on the building's fitted step vectors: ``"em"``: hard EM (Viterbi training,
        thesis §8.3.2, Eq. 8.12), ``walk_pdr_iters`` rounds of a Viterbi decode and the
        gain re-estimated from the decoded path (the transitions' weighted least
        squares), bounded, then the final decode; ``"soft_em"``: the same from the
        smoothed posterior's mean path; ``"bank"``: the gains of ``walk_pdr_scales`` x
        ``walk_pdr_headings`` each decoded forward, the smoothed posterior the mixture
        by each gain's walk likelihood and the online one by its likelihood so far
        (causal). The EM variants leave the online estimate at ``g = 1`` (the walk's
        future is not known online).
    walk_pdr_iters : int
        EM rounds.
    walk_stride_range : (float, float)
        Bounds of ``|g|`` (a factor on the building's stride).
    walk_heading_range : float
        Bound of ``|arg g|`` (rad, an offset on the building's heading offset).
    walk_pdr_scales, walk_pdr_headings : tuple of float
        The bank's stride factors and heading offsets (rad).
    walk_pdr_prior_sd : float or None
        A Gaussian prior on the walk's gain around 1 (the building's fit) with this
        spread: the EM's M-step is its MAP estimate, the bank's hypotheses are weighted
        by it; None: none (flat within the bounds).
    reset : float
        rho, a per-bin probability of the decode jumping to a broad distribution (the
        reset of :mod:`oil.matching.decode`: ``(1 - rho) P_t + rho 1 r_t^T``, a rank-1
        term, O(N) a bin), so a walk matched to a wrong basin can leave it (thirteenth
        round of docs/mall.md). The PDR transitions are unnormalised Gaussians of peak 1
        (a row sums to about one on open floor), so rho is on their scale. Default 0: the
        plain decode, bit for bit.
    reset_to : {"uniform", "wifi"}
        Where a reset lands: uniform over the floor's cells, or in proportion to the
        bin's WiFi likelihood (uniform in a bin without a scan).
    reset_fit : bool
        Choose rho per floor from ``reset_grid`` on the training walks' held-out half
        (:func:`fit_reset`: fingerprints of one half, up to ``reset_fit_walks`` walks of
        the other decoded with each rho, the least mean smoothed error wins; ties: the
        smaller) instead of the fixed ``reset``.
    reset_grid : tuple of float
        The rho values tried by ``reset_fit``.
    reset_fit_walks : int
        At most this many held-out walks a floor decoded by ``reset_fit``.
    folds, seed : int
        Cross-validation folds per floor and their seed.

    Examples
    --------
    >>> from oil.eval.mall import MallConfig
    >>> cfg = MallConfig()
    >>> cfg.cells, cfg.spacing, cfg.displacement.sigma0, cfg.wifi_scale, cfg.folds
    ('area', 1.5, 0.5, 1.0, 5)
    """

    cells: str = "area"  # "area": walkable grid around the network; "route": along its edges
    spacing: float = 1.5  # m, grid step ("area") or cell length along route edges ("route")
    area_radius: float = 6.0  # m, "area" cells lie within this distance of a route edge
    bandwidth: float = 1.5  # m, fingerprint kernel
    prior_weight: float = 0.05  # m-estimate weight towards the floor's mean scan
    #: what a cell's fingerprint is shrunk towards: "floor_mean" or "path_loss" (each AP's
    #: log-distance model, thesis Eq. 2.1, fitted to the kernel means), with its own weight
    spatial_prior: str = "floor_mean"
    path_loss_prior_weight: float = 0.5
    max_age: float = 8.0  # s, readings older than this at scan time are dropped
    bin_s: float = 1.0  # s, HMM time step
    #: point estimate of a posterior: its mean over the cells within this radius (m) of
    #: its mode (a multimodal posterior's global mean can fall between the modes);
    #: ``None`` = the global mean
    local_radius: float | None = 6.0
    min_readings: int = 5  # APs heard fewer times in training are dropped
    #: factor on the fitted WiFi inverse temperature in the fused HMM: the temperature is
    #: fitted per scan, but consecutive scans share cached readings (``max_age`` spans
    #: several scans), so a walk's scans are not independent evidence
    wifi_scale: float = 1.0
    displacement: DisplacementParams = field(
        default_factory=lambda: DisplacementParams(sigma0=0.5, sigma_per_m=0.1)
    )
    pdr: PDRParams = field(default_factory=PDRParams)
    #: enter each distinct (BSSID, last_seen) reading once: a scan's readings already
    #: reported by an earlier scan (the phone's cache) are left out of its emission, and
    #: the scan is placed in time at the median last_seen of its new readings
    dedup: bool = False
    #: place the training scans along each survey walk's own dead reckoning fitted
    #: through its waypoints (:func:`oil.fingerprint.cells.survey_path`), not along the
    #: straight lines between them
    survey_pdr: bool = False
    #: place each training reading at its own heard time along the survey path (the
    #: scan's "not heard" zeros at its median heard time; twelfth round of docs/mall.md)
    reading_times: bool = False
    survey_max_age: float | None = None  # s, training readings' max age (None: max_age)
    #: the test side: each heard reading's share of its scan's (kernel-mean) emission
    #: enters at its own heard-time bin, the rest at the scan's (CellWiFiModel.reading_shift)
    reading_bins: bool = False
    #: point estimate of each posterior: ``"local_mean"`` (the mean within
    #: ``local_radius`` of the mode), ``"median"`` (the spatial median, least expected
    #: distance) or ``"map"`` (the most likely cell)
    point: str = "local_mean"
    #: before the first state and after the last, move the smoothed estimate by the steps
    #: taken in between (instead of holding the end state)
    ends_pdr: bool = False
    #: widen the fingerprint kernel where the survey is sparse: a cell's bandwidth is at
    #: least the distance to its ``adaptive_k``-th nearest training scan (None: off)
    adaptive_k: int | None = None
    #: a WiFi variance per cell from its survey support, fitted on the held-out half (the
    #: kappa grid stops at 0.25: a fit at kappa 1 lost one F3 walk by 80 m, docs/mall.md)
    wifi_support: bool = True
    wifi_support_kappas: tuple[float, ...] = SUPPORT_KAPPAS
    wifi_support_alphas: tuple[float, ...] = SUPPORT_ALPHAS
    #: ``eps`` searched with kappa, alpha and beta, not fixed at the plain fit's (tenth
    #: round of docs/mall.md; off: one fold measured)
    wifi_support_joint_eps: bool = False
    #: the WiFi emission as a mixture over the survey scans (eighth round of docs/mall.md)
    wifi_mixture: bool = False
    wifi_mixture_headings: tuple[float, ...] = (0.0,)  # von Mises concentrations tried
    wifi_mixture_bandwidth: float | None = None  # m, the mixture's kernel (None: bandwidth)
    #: the kernel-mean and mixture emissions blended log-linearly, the weight fitted per
    #: floor on the held-out half (ninth round of docs/mall.md)
    wifi_blend: bool = False
    wifi_blend_weights: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0)
    wifi_blend_scales: tuple[float, ...] = (0.5, 0.71, 1.0, 1.41, 2.0)
    #: per-AP weights of the WiFi distance from residual variances ("none", "ap",
    #: "ap_level"; docs/mall.md, "per-access-point noise")
    wifi_ap_noise: str = "none"
    wifi_ap_noise_m: float = 20.0
    wifi_ap_noise_powers: tuple[float, ...] = (0.5, 1.0)
    wifi_ap_noise_expected: float = 5.0
    wifi_ap_noise_drop: float | None = None
    wifi_ap_noise_fixed_support: bool = False
    heading_window: float = 2.0  # s, the steps before a scan that give its heading
    #: the magnetometer's emission (:mod:`oil.matching.magnetic`) in the HMM
    magnetic: bool = False
    mag_features: tuple[str, ...] = ("norm",)
    mag_weight: float = 1.0
    mag_noise: float = 1.0  # µT, in quadrature with each cell's spread
    mag_eps: float = 1e-3
    mag_bandwidth: float = 1.5  # m
    mag_prior_weight: float = 1.0  # 1 s samples
    #: "none": the test walk's features as measured; "running": minus the running mean
    #: of the walk's bins so far, plus the floor's mean (a causal per-walk offset)
    mag_offset: str = "none"
    mag_offset_sd: float = 3.0  # µT, a walk's offset ("em")
    #: rounds of removing each training walk's mean residual before the final fit
    mag_calibrate: int = 0
    #: learn mag_weight per floor on held-out training walks (fit_mag_weight)
    mag_weight_fit: bool = False
    mag_weight_grid: tuple[float, ...] = (0.0, 0.5, 1.0)
    mag_fit_walks: int = 12
    mag_fit_swap: bool = False
    #: per-walk PDR calibration of the test walk: "none", "em" (hard EM, thesis §8.3.2),
    #: "soft_em" (EM on the smoothed mean path) or "bank" (hypotheses by likelihood)
    walk_pdr: str = "none"
    walk_pdr_iters: int = 2
    walk_stride_range: tuple[float, float] = (0.85, 1.15)  # bounds of |g|
    walk_heading_range: float = 0.2  # rad, bound of |arg g|
    walk_pdr_scales: tuple[float, ...] = (0.9, 1.0, 1.1)
    walk_pdr_headings: tuple[float, ...] = (-0.1, 0.0, 0.1)  # rad
    walk_pdr_prior_sd: float | None = None  # prior spread of the gain around 1
    #: the decode's reset (thirteenth round of docs/mall.md): a per-bin probability of
    #: jumping to the floor's cells uniformly ("uniform") or by the bin's WiFi ("wifi")
    reset: float = 0.0
    reset_to: str = "uniform"
    reset_fit: bool = False  # rho per floor from reset_grid on the held-out half
    reset_grid: tuple[float, ...] = (0.0, 1e-3, 1e-2)
    reset_fit_walks: int = 12
    folds: int = 5
    seed: int = 0


@dataclass(frozen=True, eq=False)
class TraceInput:
    """What a phone has of one walk: its steps and its WiFi scans (no ground truth).

    Parameters
    ----------
    name : str
        The trace's name.
    duration : float
        The walk's length (s).
    steps : StepTrack
        The detected steps.
    scans : list of (tuple of str, array, float)
        Each scan's BSSIDs, RSSI (dBm) and when it was heard (s).
    new : tuple of array, optional
        Per scan, a boolean mask of its readings (BSSID, last_seen) no earlier scan
        reported (default: all new).
    new_t : array, optional
        Per scan, the median last_seen of its new readings (NaN without any; default: the
        scans' heard times).
    mag_t, mag_f : array (n,), array (n, 3), optional
        Magnetometer sample times and their world-frame features, the columns
        :data:`oil.matching.magnetic.FEATURES` (default: none).
    heard : tuple of array, optional
        Per scan, each reading's heard time (``last_seen``, s; default: unknown).

    Examples
    --------
    >>> from oil.motion.pdr import StepTrack
    >>> ti = TraceInput("w1", 10.0, StepTrack(np.empty(0), np.empty(0)),
    ...                 [(("aa",), np.array([-50.0]), 0.8)])
    >>> ti.duration, len(ti.scans), len(ti.steps.t)
    (10.0, 1, 0)
    """

    name: str
    duration: float
    steps: StepTrack
    scans: list[tuple[tuple[str, ...], np.ndarray, float]]  # bssids, rssi, heard time
    new: tuple[np.ndarray, ...] | None = None  # per scan: readings no earlier scan reported
    new_t: np.ndarray | None = None  # per scan: median last_seen of its new readings
    mag_t: np.ndarray | None = None  # magnetometer sample times
    mag_f: np.ndarray | None = None  # (n, 3) world-frame features, columns FEATURES
    heard: tuple[np.ndarray, ...] | None = None  # per scan: each reading's last_seen

    def phone_heard(self, dedup: bool = False) -> list[np.ndarray]:
        """Per scan of :meth:`phone_scans`, each reading's heard time (``last_seen``; the
        scan's time for every reading where they are not known)."""
        scans, _ = self.phone_scans(dedup)
        if self.heard is None:
            return [np.full(len(s[0]), s[2]) for s in scans]
        if not dedup or self.new is None or self.new_t is None:
            return list(self.heard)
        return [self.heard[i] for i, m in enumerate(self.new) if m.any()]

    def phone_scans(
        self, dedup: bool = False
    ) -> tuple[list[tuple[tuple[str, ...], np.ndarray, float]], list[np.ndarray] | None]:
        """The scans the matcher enters and the readings each leaves out: all of them as
        reported (``None``), or, with ``dedup``, the scans with a new reading, at their
        new readings' median time, leaving out the readings already reported."""
        if not dedup or self.new is None or self.new_t is None:
            return self.scans, None
        keep = [i for i, m in enumerate(self.new) if m.any()]
        scans = [(self.scans[i][0], self.scans[i][1], float(self.new_t[i])) for i in keep]
        return scans, [~self.new[i] for i in keep]

    def mag_bins(self, edges: np.ndarray, features: Sequence[str]) -> np.ndarray:
        """(B, k) the walk's magnetic ``features`` averaged per bin (NaN: no sample)."""
        cols = [FEATURES.index(f) for f in features]
        if self.mag_t is None or self.mag_f is None or len(self.mag_t) == 0:
            return np.full((len(edges) - 1, len(cols)), np.nan)
        return binned_features(self.mag_t, self.mag_f[:, cols], edges)


def trace_input(tr: MallTrace, cfg: MallConfig) -> TraceInput:
    """The phone's side of a trace: steps from the IMU, scans kept fresh (``cfg.max_age``).

    Parameters
    ----------
    tr : MallTrace
        The trace.
    cfg : MallConfig
        Supplies ``pdr`` and ``max_age``.

    Returns
    -------
    TraceInput
        Each scan heard at the median time of its readings.

    Examples
    --------
    Four seconds of a 2 Hz bounce (eight steps) and one scan:

    >>> at, e = np.arange(200) / 50.0, np.empty(0)
    >>> acc = np.c_[np.zeros(200), np.zeros(200), 9.81 + 2.0 * np.sin(4 * np.pi * at)]
    >>> tr = MallTrace("w", "F1", at, acc, e, np.empty((0, 3)), e, np.empty((0, 4)),
    ...                np.array([1.0, 1.0]), np.array(["aa", "bb"], dtype=object),
    ...                np.array([-50.0, -70.0]), np.array([0.8, 0.9]), e, np.empty((0, 2)))
    >>> ti = trace_input(tr, MallConfig())
    >>> ti.duration, len(ti.steps.t), [(b, round(h, 2)) for b, _, h in ti.scans]
    (3.98, 8, [(('aa', 'bb'), 0.85)])
    """
    steps = step_track(tr.acc_t, tr.acc, rot_t=tr.rot_t, rot=tr.rot, params=cfg.pdr)
    fresh = tr.fresh_scans(cfg.max_age)
    scans = [(s.bssids, s.rssi, float(np.median(s.heard))) for s in fresh]
    seen: set[tuple[str, float]] = set()
    new, new_t = [], np.full(len(fresh), np.nan)
    for i, s in enumerate(fresh):  # a walk's few dozen scans
        keys = list(zip(s.bssids, np.round(s.heard, 3).tolist(), strict=True))
        m = np.array([k not in seen for k in keys], bool)
        seen.update(keys)
        new.append(m)
        if m.any():
            new_t[i] = float(np.median(s.heard[m]))
    world = world_field(tr.mag_t, tr.mag, tr.rot_t, tr.rot)
    mag_t = tr.mag_t if len(world) else np.empty(0)
    mag_f = world_features(world, FEATURES)
    heard = tuple(np.asarray(s.heard, float) for s in fresh)
    return TraceInput(tr.name, tr.duration, steps, scans, tuple(new), new_t, mag_t, mag_f, heard)


@dataclass(frozen=True, eq=False)
class FloorModel:
    """One floor's device-side model: cells, fingerprints + WiFi emission, motion.

    Parameters
    ----------
    floor : str
        The floor's name.
    cells : RouteCells
        The state cells.
    fingerprints : CellFingerprints
        Per-cell mean scans.
    wifi : CellWiFiModel
        The WiFi emission over the cells.
    motion : CellMotionModel
        The step-displacement transitions.
    magnetic : MagFingerprints, optional
        The magnetic fingerprints (all of :data:`~oil.matching.magnetic.FEATURES`), with
        ``MallConfig.magnetic``.
    mag_weight : float, optional
        The floor's learned magnetic weight (``MallConfig.mag_weight_fit``).
    reset : float, optional
        The floor's reset probability chosen on the held-out half (``MallConfig.reset_fit``).

    Examples
    --------
    >>> cells, walk = _example_corridor()  # 10 m corridor, 1 m/s walks; AP a fades, b grows
    >>> cfg = MallConfig(min_readings=1)
    >>> m = fit_floor(cells, [walk(f"w{i}") for i in range(4)], cfg)
    >>> m.floor, m.cells.n, m.fingerprints.ap_ids, m.wifi.n_cells
    ('F1', 11, ('a', 'b'), 11)
    """

    floor: str
    cells: RouteCells
    fingerprints: CellFingerprints
    wifi: CellWiFiModel
    motion: CellMotionModel
    magnetic: MagFingerprints | None = None
    mag_weight: float | None = None
    reset: float | None = None


@dataclass(frozen=True, eq=False)
class TrackEstimate:
    """A decoded walk: bin centres with smoothed / online positions and the WiFi-only
    per-scan positions; ``floor`` the identified floor.

    Parameters
    ----------
    floor : str
        The identified floor.
    t : array (T,)
        The time of each state (the end of its bin, s).
    smoothed, online : array (T, 2)
        Forward-backward and forward (causal) point estimates.
    wifi_t, wifi_xy : array (S,), array (S, 2)
        The scans' times and WiFi-only positions.
    states : array (T,)
        The smoothed posterior's most likely cell per bin.
    pdr_t, pdr_cum : array (n,), array (n, 2)
        Step times and the cumulative step displacement.
    mass : array (T,)
        Smoothed posterior mass near the estimate (a confidence).
    first_fix : int
        The first state with a WiFi emission.
    ends_pdr : bool
        :meth:`smoothed_at` moves the end states by the steps beyond them.

    Examples
    --------
    Walking east at 1 m/s, a step every second, the first scan in state 1:

    >>> t, zeros = np.array([1.0, 2.0, 3.0, 4.0]), np.zeros(4)
    >>> est = TrackEstimate("F1", t, np.c_[t, zeros], np.c_[t, zeros + 1.0], np.array([2.0]),
    ...                     np.array([[2.0, 0.0]]), np.zeros(4, int), t - 0.5,
    ...                     np.c_[t, zeros], np.full(4, 0.5), first_fix=1)
    >>> est.online_at(np.array([3.2, 3.6, 0.0])).tolist()  # moved by steps since, or back
    [[3.0, 1.0], [4.0, 1.0], [0.0, 1.0]]
    >>> est.smoothed_at(np.array([0.0, 2.5])).tolist()  # held before the first state
    [[1.0, 0.0], [2.5, 0.0]]
    >>> replace(est, ends_pdr=True).smoothed_at(np.array([0.0, 2.5])).tolist()  # moved back
    [[0.0, 0.0], [2.5, 0.0]]
    """

    floor: str
    t: np.ndarray
    smoothed: np.ndarray  # (T, 2)
    online: np.ndarray  # (T, 2)
    wifi_t: np.ndarray
    wifi_xy: np.ndarray  # (S, 2)
    states: np.ndarray  # (T,) MAP cell per bin of the smoothed posterior
    pdr_t: np.ndarray  # step times
    pdr_cum: np.ndarray  # (n_steps, 2) cumulative step displacement
    mass: np.ndarray  # (T,) smoothed posterior mass near the estimate (a confidence)
    first_fix: int = 0  # first state with a WiFi emission
    ends_pdr: bool = False  # smoothed_at: end states moved by the steps beyond them

    def smoothed_at(self, t: np.ndarray) -> np.ndarray:
        """Smoothed positions at times ``t``, interpolated between states; outside them
        the end state, held or (``ends_pdr``) moved by the steps taken in between."""
        xy = _interp_xy(t, self.t, self.smoothed)
        if not self.ends_pdr or len(self.t) == 0:
            return xy
        for out, k in ((t < self.t[0], 0), (t > self.t[-1], len(self.t) - 1)):
            if out.any():
                xy[out] += self._cum(t[out]) - self._cum(self.t[k : k + 1])
        return xy

    def online_at(self, t: np.ndarray) -> np.ndarray:
        """Causal positions at times ``t``: the last filtered estimate at or before each
        time, moved on by the steps taken since. Before the first fix (the first state
        with a scan) nothing is known yet: those times take the first fix, moved back by
        the steps in between."""
        k = np.maximum(np.searchsorted(self.t, t, side="right") - 1, self.first_fix)
        k = np.minimum(k, len(self.t) - 1)
        return self.online[k] + self._cum(t) - self._cum(self.t[k])

    def _cum(self, t: np.ndarray) -> np.ndarray:
        if len(self.pdr_t) == 0:
            return np.zeros((len(t), 2))
        j = np.searchsorted(self.pdr_t, t, side="right") - 1
        return np.where(j[:, None] >= 0, self.pdr_cum[np.clip(j, 0, None)], 0.0)


def _truth_cells(cells: RouteCells, xy: np.ndarray) -> np.ndarray:
    from scipy.spatial import cKDTree

    return np.asarray(cKDTree(cells.xy).query(xy)[1])


def fingerprint_args(cfg: MallConfig) -> dict[str, Any]:
    """The keyword arguments of :func:`oil.fingerprint.cells.fit_cell_fingerprints` (and of
    the held-out halves of :mod:`oil.matching.emission`) that ``cfg`` sets.

    Parameters
    ----------
    cfg : MallConfig
        ``bandwidth``, ``spatial_prior`` and its weight (``prior_weight`` or
        ``path_loss_prior_weight``), ``adaptive_k``.

    Returns
    -------
    dict
        ``bandwidth``, ``prior_weight``, ``adaptive_k`` and ``prior``.

    Examples
    --------
    >>> fingerprint_args(MallConfig(spatial_prior="path_loss"))["prior_weight"]
    0.5
    """
    path_loss = cfg.spatial_prior == "path_loss"
    return {
        "bandwidth": cfg.bandwidth,
        "prior_weight": cfg.path_loss_prior_weight if path_loss else cfg.prior_weight,
        "adaptive_k": cfg.adaptive_k,
        "prior": cfg.spatial_prior,
    }


def _fingerprint_fit(cfg: MallConfig) -> Callable[[RouteCells, PlacedScans], CellFingerprints]:
    """:func:`oil.fingerprint.cells.fit_cell_fingerprints` with ``cfg``'s settings."""
    args = fingerprint_args(cfg)

    def fit(cells: RouteCells, placed: PlacedScans) -> CellFingerprints:
        return fit_cell_fingerprints(cells, placed, **args)

    return fit


def floor_cells(net: RouteNetwork, floor: Floor, cfg: MallConfig) -> RouteCells:
    """The state cells of one floor, as configured.

    Parameters
    ----------
    net : RouteNetwork
        The building's route network.
    floor : Floor
        The floor.
    cfg : MallConfig
        ``cells``, ``spacing`` and ``area_radius``.

    Returns
    -------
    RouteCells
        Area or route cells.

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> from oil.routes.build import build_route_network
    >>> b = Building.example()
    >>> net = build_route_network(b)
    >>> floor_cells(net, b.floors[0], MallConfig(cells="route", spacing=2.0)).n
    27
    >>> floor_cells(net, b.floors[0], MallConfig()).n  # a 1.5 m walkable grid
    65
    """
    if cfg.cells == "area":
        return area_cells(net, floor, cfg.spacing, cfg.area_radius)
    if cfg.cells == "route":
        return route_cells(net, floor.name, cfg.spacing)
    raise ValueError(f"MallConfig.cells must be 'area' or 'route', not {cfg.cells!r}")


def survey_scans(ti: TraceInput, tr: MallTrace, cfg: MallConfig) -> list[tuple[Any, ...]]:
    """A training walk's scans as :func:`oil.fingerprint.cells.place_scans` takes them:
    the phone's (``ti.scans``), or with ``cfg.survey_max_age`` those of the trace kept that
    fresh, and with ``cfg.reading_times`` each with its readings' heard times.

    Parameters
    ----------
    ti : TraceInput
        The walk's phone side.
    tr : MallTrace
        The trace (its readings and their ``last_seen``).
    cfg : MallConfig
        ``max_age``, ``survey_max_age`` and ``reading_times``.

    Returns
    -------
    list of tuple
        ``(bssids, rssi, heard_time)``, with ``reading_times`` and a fourth element, the
        readings' heard times.

    Examples
    --------
    >>> e = np.empty(0)
    >>> tr = MallTrace("w", "F1", e, np.empty((0, 3)), e, np.empty((0, 3)), e,
    ...                np.empty((0, 4)), np.array([4.0, 4.0]), np.array(["aa", "bb"]),
    ...                np.array([-50.0, -70.0]), np.array([1.0, 3.0]), e, np.empty((0, 2)))
    >>> ti = trace_input(tr, MallConfig())
    >>> [s[2] for s in survey_scans(ti, tr, MallConfig())]
    [2.0]
    >>> survey_scans(ti, tr, MallConfig(reading_times=True))[0][3].tolist()
    [1.0, 3.0]
    >>> len(survey_scans(ti, tr, MallConfig(survey_max_age=2.0))[0][0])  # "aa" is 3 s old
    1
    """
    if not cfg.reading_times and cfg.survey_max_age is None:
        return list(ti.scans)
    age = cfg.max_age if cfg.survey_max_age is None else cfg.survey_max_age
    out: list[tuple[Any, ...]] = []
    for s in tr.fresh_scans(age):
        sc = (s.bssids, s.rssi, float(np.median(s.heard)))
        out.append((*sc, s.heard) if cfg.reading_times else sc)
    return out


def fit_floor(
    cells: RouteCells,
    train: Sequence[tuple[TraceInput, MallTrace]],
    cfg: MallConfig,
) -> FloorModel:
    """Fingerprints, WiFi temperature and motion model of one floor from training walks.

    Parameters
    ----------
    cells : RouteCells
        The floor's cells (:func:`floor_cells`).
    train : sequence of (TraceInput, MallTrace)
        The training walks with their waypoints (which place their scans).
    cfg : MallConfig
        Fingerprint, WiFi and motion settings.

    Returns
    -------
    FloorModel
        The floor's model.

    Examples
    --------
    >>> cells, walk = _example_corridor()  # 10 m corridor, 1 m/s walks; AP a fades, b grows
    >>> cfg = MallConfig(min_readings=1)
    >>> model = fit_floor(cells, [walk(f"w{i}") for i in range(4)], cfg)
    >>> scan = [(("a", "b"), np.array([-65.0, -45.0]))]  # heard at x = 7 m
    >>> round(float(model.wifi.positions(model.wifi.sq_distance(model.wifi.batch(scan)))[0, 0]))
    7
    """
    _check_wifi_options(cfg)
    walks = [(survey_scans(ti, tr, cfg), tr.way_t, tr.way_xy) for ti, tr in train]
    paths = [_survey_path(ti, tr, cfg) for ti, tr in train] if cfg.survey_pdr else None
    placed = place_scans(walks, min_readings=cfg.min_readings, paths=paths)
    # temperature: fingerprints from even walks, scored on the odd ones (as the service
    # fits the emission it serves with a floor's cell fingerprints)
    half_fit = held_out_half(
        cells, walks, **fingerprint_args(cfg), paths=paths,
        held=[ti.phone_scans(cfg.dedup) for ti, _ in train],
    )  # fmt: skip
    if isinstance(half_fit, str):
        raise ValueError(f"floor {cells.floor!r}: cannot fit the WiFi emission ({half_fit})")
    kappas = cfg.wifi_support_kappas if cfg.wifi_support else ()
    if cfg.wifi_ap_noise != "none":
        em = _fit_ap_noise(cells, walks, paths, train, half_fit, cfg)
    else:
        em = half_fit.fit(kappas, cfg.wifi_support_alphas, joint_eps=cfg.wifi_support_joint_eps)
    beta, eps, kappa, alpha = em.beta, em.eps, em.kappa, em.alpha * cfg.wifi_scale
    point_beta = half_fit.model.fit_point_beta(half_fit.batch, half_fit.xy)
    fp_a = half_fit.model.fingerprints
    half = np.arange(len(walks)) % 2 == 0
    pick = np.flatnonzero(half)
    a = place_scans(
        [walks[i] for i in pick], min_readings=1, paths=[paths[i] for i in pick] if paths else None
    )
    fit = _fingerprint_fit(cfg)
    fp = fit(cells, placed)
    (beta, eps, kappa, alpha, heading_kappa), mixture, blend = _fit_wifi_options(
        half_fit, (fp, placed), (fp_a, a), train, half, (beta, eps, kappa, alpha), cfg
    )
    wifi = CellWiFiModel(
        fp, beta * cfg.wifi_scale, eps, kappa=kappa, alpha=alpha, mixture=mixture,
        heading_kappa=heading_kappa, noise=em.ap_noise, **blend,
    )  # fmt: skip
    wifi.point_beta = point_beta
    mag = fit_floor_magnetic(cells, train, cfg) if cfg.magnetic else None
    motion = CellMotionModel(cells, cfg.displacement)
    temperature = (beta * cfg.wifi_scale, eps, kappa, alpha, heading_kappa)
    mag_weight = (
        _fit_floor_mag_weight(cells, train, walks, half, (fp_a, a), temperature, motion, cfg, blend)
        if cfg.magnetic and cfg.mag_weight_fit else None
    )  # fmt: skip
    reset = _fit_floor_reset(
        cells, train, half, (fp_a, a), temperature, motion, cfg, blend, mag_weight
    )
    return FloorModel(cells.floor, cells, fp, wifi, motion, mag, mag_weight, reset)


def _check_wifi_options(cfg: MallConfig) -> None:
    """The WiFi options :func:`fit_floor` cannot combine."""
    if cfg.wifi_blend and cfg.wifi_mixture:
        raise ValueError("MallConfig.wifi_blend blends the mixture in: without wifi_mixture")
    if cfg.wifi_ap_noise not in ("none", "ap", "ap_level"):
        raise ValueError(f"MallConfig.wifi_ap_noise must be 'none', 'ap' or 'ap_level', "
                         f"not {cfg.wifi_ap_noise!r}")  # fmt: skip
    if cfg.wifi_ap_noise != "none" and (cfg.wifi_mixture or cfg.wifi_blend or cfg.mag_weight_fit):
        raise ValueError("MallConfig.wifi_ap_noise is not combined with wifi_mixture, "
                         "wifi_blend or mag_weight_fit")  # fmt: skip


def _fit_ap_noise(
    cells: RouteCells,
    walks: Sequence[Any],
    paths: Sequence[tuple[np.ndarray, np.ndarray]] | None,
    train: Sequence[tuple[TraceInput, MallTrace]],
    half_fit: HeldOutHalf,
    cfg: MallConfig,
) -> EmissionParams:
    """``cfg.wifi_ap_noise``: per-AP weights from the swapped half's residuals, kept if
    they score better on ``half_fit`` (:func:`oil.matching.emission.fit_noise_emission`)."""
    swapped = swapped_half(
        cells, walks, **fingerprint_args(cfg), paths=paths,
        held=[ti.phone_scans(cfg.dedup) for ti, _ in train],
    )  # fmt: skip
    kappas = cfg.wifi_support_kappas if cfg.wifi_support else ()
    if isinstance(swapped, str):
        return half_fit.fit(kappas, cfg.wifi_support_alphas, joint_eps=cfg.wifi_support_joint_eps)
    noise = fit_ap_noise(swapped, prior_count=cfg.wifi_ap_noise_m,
                         expected=cfg.wifi_ap_noise_expected,
                         levels=cfg.wifi_ap_noise == "ap_level",
                         drop_ratio=cfg.wifi_ap_noise_drop)  # fmt: skip
    return fit_noise_emission(half_fit, noise, cfg.wifi_ap_noise_powers, kappas,
                              cfg.wifi_support_alphas, cfg.wifi_support_joint_eps,
                              cfg.wifi_ap_noise_fixed_support)  # fmt: skip


def _fit_wifi_options(
    half_fit: HeldOutHalf,
    full: tuple[CellFingerprints, PlacedScans],
    even: tuple[CellFingerprints, PlacedScans],
    train: Sequence[tuple[TraceInput, MallTrace]],
    half: np.ndarray,
    kernel: tuple[float, float, float, float],
    cfg: MallConfig,
) -> tuple[tuple[float, float, float, float, float], ScanMixture | None, dict[str, Any]]:
    """The WiFi options' emission, fitted on the held-out half: the mixture
    (``cfg.wifi_mixture``) or the blend (``cfg.wifi_blend``) in place of, or with, the
    kernel-mean emission ``kernel`` = (beta, eps, kappa, alpha); ((beta, eps, kappa, alpha,
    heading_kappa), the mixture or None, the blend's model arguments). ``full``: every
    walk's fingerprints and placed scans; ``even``: the even walks' (``half``)."""
    (fp, placed), (fp_a, a) = full, even
    beta, eps, kappa, alpha = kernel
    pick = np.flatnonzero(half)
    mixture, heading_kappa = None, 0.0
    if cfg.wifi_mixture:
        held = [p for p, h in zip(train, half, strict=True) if not h]
        mix_a = CellWiFiModel(fp_a, mixture=_mixture(fp_a, a, [train[int(i)] for i in pick], cfg))
        beta, eps, heading_kappa = mix_a.fit_mixture(
            half_fit.batch, half_fit.xy, _scan_headings(held, cfg),
            heading_kappas=cfg.wifi_mixture_headings,
        )  # fmt: skip
        kappa = alpha = 0.0
        mixture = _mixture(fp, placed, train, cfg)
    blend: dict[str, Any] = {}
    if cfg.wifi_blend:
        blend = _fit_blend(half_fit, a, [train[int(i)] for i in pick],
                           [p for p, h in zip(train, half, strict=True) if not h], cfg)  # fmt: skip
        if "kernel_scale" in blend:  # w = 0 with its scale and eps refitted (a control)
            eps, sc = blend.pop("eps"), blend.pop("kernel_scale")
            beta, alpha = beta * sc, alpha * sc
        elif blend:
            eps, heading_kappa = blend.pop("eps"), blend.pop("heading_kappa")
            blend["mixture_beta"] *= cfg.wifi_scale
            mixture = _mixture(fp, placed, train, cfg)
    return (beta, eps, kappa, alpha, heading_kappa), mixture, blend


def _fit_blend(
    half_fit: HeldOutHalf,
    placed_a: PlacedScans,
    train_a: Sequence[tuple[TraceInput, MallTrace]],
    held: Sequence[tuple[TraceInput, MallTrace]],
    cfg: MallConfig,
) -> dict[str, Any]:
    """The blend of ``cfg.wifi_blend`` fitted on the held-out half: the mixture over the
    even walks' scans ``placed_a`` (``train_a``) gets its own beta (and heading
    concentration) by :meth:`~oil.matching.wifi.CellWiFiModel.fit_mixture`, then ``w``,
    the scale and ``eps`` by :meth:`~oil.matching.wifi.CellWiFiModel.fit_blend` with the
    kernel-mean emission as fitted (``half_fit.model``). Returns the blend's
    :class:`~oil.matching.wifi.CellWiFiModel` keywords with ``eps`` and
    ``heading_kappa``, or {} where ``w = 0`` wins (the kernel-mean emission unchanged),
    or, where a 0 in ``wifi_blend_weights`` wins with another scale or ``eps`` (the
    kernel-mean emission refitted: a control), ``kernel_scale`` and ``eps``."""
    k = half_fit.model
    fp_a = k.fingerprints
    mix = _mixture(fp_a, placed_a, train_a, cfg)
    heading = _scan_headings(held, cfg)
    beta_m, _, hk = CellWiFiModel(fp_a, mixture=mix).fit_mixture(
        half_fit.batch, half_fit.xy, heading, heading_kappas=cfg.wifi_mixture_headings
    )
    both = CellWiFiModel(fp_a, k.beta, k.eps, kappa=k.kappa, alpha=k.alpha, mixture=mix,
                         heading_kappa=hk, mixture_beta=beta_m)  # fmt: skip
    w, scale, eps = both.fit_blend(
        half_fit.batch, half_fit.xy, heading,
        weights=cfg.wifi_blend_weights, scales=cfg.wifi_blend_scales,
    )  # fmt: skip
    if w == 0 and (scale, eps) == (1.0, k.eps):
        return {}
    if w == 0:  # a 0 in the weights' grid: the kernel-mean emission rescaled, eps refitted
        return {"kernel_scale": scale, "eps": eps}
    return {"blend": w, "blend_scale": scale, "mixture_beta": beta_m, "eps": eps,
            "heading_kappa": hk}  # fmt: skip


def _mixture(
    fp: CellFingerprints,
    placed: PlacedScans,
    train: Sequence[tuple[TraceInput, MallTrace]],
    cfg: MallConfig,
) -> ScanMixture:
    """The survey scans ``placed`` (from the walks ``train``) as the mixture emission's
    components, each with its walking heading."""
    heading = []
    for ti, tr in train:  # in the order and with the span of place_scans
        if not ti.scans:
            continue
        t = np.array([s[2] for s in ti.scans], float)
        t = t[(t >= tr.way_t[0]) & (t <= tr.way_t[-1])]
        heading.append(heading_at(ti.steps, t, cfg.heading_window))
    h = np.concatenate(heading) if heading else np.empty(0)
    return ScanMixture.from_survey(
        fp, placed, h if len(h) == placed.x.shape[0] else None, cfg.wifi_mixture_bandwidth
    )


def _scan_headings(walks: Sequence[tuple[TraceInput, MallTrace]], cfg: MallConfig) -> np.ndarray:
    """The walking headings of the held-out walks' phone scans within their waypoints'
    span (the scans :func:`fit_floor` scores the temperature on, in that order)."""
    out = [np.empty(0)]
    for ti, tr in walks:
        sc, _ = ti.phone_scans(cfg.dedup)
        t = np.array([s[2] for s in sc], float)
        t = t[(t >= tr.way_t[0]) & (t <= tr.way_t[-1])]
        out.append(heading_at(ti.steps, t, cfg.heading_window))
    return np.concatenate(out)


def _fit_floor_mag_weight(
    cells: RouteCells,
    train: Sequence[tuple[TraceInput, MallTrace]],
    walks: Sequence[tuple[Any, np.ndarray, np.ndarray]],
    half: np.ndarray,
    half_a: tuple[CellFingerprints, PlacedScans],
    temperature: tuple[float, float, float, float, float],
    motion: CellMotionModel,
    cfg: MallConfig,
    blend: dict[str, Any] | None = None,
) -> float:
    """The floor's magnetic weight, fitted on the held-out half (``cfg.mag_weight_fit``);
    ``half_a`` the first half's fingerprints and placed scans, ``temperature`` the WiFi's
    beta, eps, kappa, alpha and (``wifi_mixture``) heading concentration, ``blend`` the
    WiFi blend's keywords (``wifi_blend``; empty: none)."""
    half_model, held = _half_model(cells, train, half, half_a, temperature, motion, cfg, blend)
    w, mean = fit_mag_weight(half_model, held, cfg)
    if cfg.mag_fit_swap and mean:  # and the halves' roles swapped, the errors averaged
        placed_b = place_scans([walks[i] for i in range(len(walks)) if not half[i]],
                               min_readings=1)  # fmt: skip
        fp_b = _fingerprint_fit(cfg)(cells, placed_b)
        other = FloorModel(
            cells.floor, cells, fp_b, _half_wifi(fp_b, placed_b, held, temperature, cfg, blend),
            motion, fit_floor_magnetic(cells, held, cfg),
        )  # fmt: skip
        train_a = [p for p, h in zip(train, half, strict=True) if h]
        _, mean_b = fit_mag_weight(other, train_a, cfg)
        mean = {k: 0.5 * (v + mean_b[k]) for k, v in mean.items()}
        w = min(mean, key=lambda k: (round(mean[k], 6), k))
    return w


def _fit_floor_reset(
    cells: RouteCells,
    train: Sequence[tuple[TraceInput, MallTrace]],
    half: np.ndarray,
    half_a: tuple[CellFingerprints, PlacedScans],
    temperature: tuple[float, float, float, float, float],
    motion: CellMotionModel,
    cfg: MallConfig,
    blend: dict[str, Any] | None,
    mag_weight: float | None,
) -> float | None:
    """The floor's reset probability fitted on the held-out half (:func:`fit_reset`, with
    ``cfg.reset_fit``; None without), the half's model decoding with the floor's learned
    magnetic weight if any."""
    if not cfg.reset_fit:
        return None
    hm, held = _half_model(cells, train, half, half_a, temperature, motion, cfg, blend)
    return fit_reset(replace(hm, mag_weight=mag_weight), held, cfg)[0]


def _half_wifi(
    fp: CellFingerprints,
    placed: PlacedScans,
    walks: Sequence[tuple[TraceInput, MallTrace]],
    temperature: tuple[float, float, float, float, float],
    cfg: MallConfig,
    blend: dict[str, Any] | None,
) -> CellWiFiModel:
    """A half's WiFi emission with the floor's fitted temperature (and mixture, blend)."""
    beta, eps, kappa, alpha, heading_kappa = temperature
    blend = blend or {}
    mix = _mixture(fp, placed, walks, cfg) if cfg.wifi_mixture or blend else None
    return CellWiFiModel(
        fp, beta, eps, kappa=kappa, alpha=alpha, mixture=mix, heading_kappa=heading_kappa,
        **blend,
    )  # fmt: skip


def _half_model(
    cells: RouteCells,
    train: Sequence[tuple[TraceInput, MallTrace]],
    half: np.ndarray,
    half_a: tuple[CellFingerprints, PlacedScans],
    temperature: tuple[float, float, float, float, float],
    motion: CellMotionModel,
    cfg: MallConfig,
    blend: dict[str, Any] | None = None,
) -> tuple[FloorModel, list[tuple[TraceInput, MallTrace]]]:
    """The model of the first half of the training walks (``half`` True) and the other
    half's walks, which it decodes to learn a setting (magnetic weight, reset)."""
    fp_a, placed_a = half_a
    train_a = [p for p, h in zip(train, half, strict=True) if h]
    mag = fit_floor_magnetic(cells, train_a, cfg) if cfg.magnetic else None
    wifi = _half_wifi(fp_a, placed_a, train_a, temperature, cfg, blend)
    held = [p for p, h in zip(train, half, strict=True) if not h]
    return FloorModel(cells.floor, cells, fp_a, wifi, motion, mag), held


def fit_mag_weight(
    model: FloorModel, held: Sequence[tuple[TraceInput, MallTrace]], cfg: MallConfig
) -> tuple[float, dict[float, float]]:
    """The floor's magnetic weight, learned as the WiFi temperature is: ``model`` fitted
    on one half of the training walks, up to ``cfg.mag_fit_walks`` walks of the other
    half (``held``, evenly picked) decoded with each weight of ``cfg.mag_weight_grid``
    (0: WiFi and motion alone); the weight of the least mean smoothed error at their
    waypoints wins (ties: the smaller weight).

    Parameters
    ----------
    model : FloorModel
        The half's model, with its magnetic fingerprints.
    held : sequence of (TraceInput, MallTrace)
        The other half's walks, with their waypoints.
    cfg : MallConfig
        The matcher's settings (``pdr`` fitted).

    Returns
    -------
    weight : float
        The chosen weight (``cfg.mag_weight`` without held-out walks).
    errors : dict of float to float
        The mean error (m) per weight.

    Examples
    --------
    >>> cells, walk = _example_corridor()  # no magnetometer: every weight ties, 0 wins
    >>> cfg = MallConfig(min_readings=1, magnetic=True)
    >>> m = fit_floor(cells, [walk(f"w{i}") for i in range(4)], cfg)
    >>> w, errs = fit_mag_weight(m, [walk("h0"), walk("h1")], cfg)
    >>> w, sorted(errs)
    (0.0, [0.0, 0.5, 1.0])
    """
    if not held or model.magnetic is None:
        return cfg.mag_weight, {}
    step = max(1, int(np.ceil(len(held) / max(cfg.mag_fit_walks, 1))))
    walks = list(held)[::step][: cfg.mag_fit_walks]
    errs: dict[float, list[np.ndarray]] = {float(w): [] for w in cfg.mag_weight_grid}
    base = replace(cfg, mag_weight_fit=False, walk_pdr="none")
    for ti, tr in walks:
        sc, ex = ti.phone_scans(cfg.dedup)
        d = (
            model.wifi.sq_distance(model.wifi.batch([s[:2] for s in sc], exclude=ex))
            if sc
            else None
        )
        for w in errs:
            c = replace(base, magnetic=w > 0, mag_weight=w)
            wp = walk_posteriors(model, ti, c, d)
            est, _ = point_estimates(wp.post, model.cells.xy, cfg.local_radius, cfg.point)
            errs[w].append(np.linalg.norm(_interp_xy(tr.way_t, wp.times, est) - tr.way_xy, axis=1))
    mean = {w: float(np.concatenate(v).mean()) for w, v in errs.items()}
    best = min(mean, key=lambda w: (round(mean[w], 6), w))
    return best, mean


def fit_reset(
    model: FloorModel, held: Sequence[tuple[TraceInput, MallTrace]], cfg: MallConfig
) -> tuple[float, dict[float, float]]:
    """The floor's reset probability, learned as the magnetic weight is
    (:func:`fit_mag_weight`): ``model`` fitted on one half of the training walks, up to
    ``cfg.reset_fit_walks`` walks of the other half decoded with each rho of
    ``cfg.reset_grid``; the rho of the least mean smoothed error at their waypoints wins
    (ties: the smaller).

    Parameters
    ----------
    model : FloorModel
        The half's model.
    held : sequence of (TraceInput, MallTrace)
        The other half's walks, with their waypoints.
    cfg : MallConfig
        The matcher's settings (``pdr`` fitted; ``reset_to`` where a reset lands).

    Returns
    -------
    reset : float
        The chosen rho (``cfg.reset`` without held-out walks).
    errors : dict of float to float
        The mean error (m) per rho.

    Examples
    --------
    >>> cells, walk = _example_corridor()  # a clean corridor: no reset needed
    >>> cfg = MallConfig(min_readings=1, reset_grid=(0.0, 0.01))
    >>> m = fit_floor(cells, [walk(f"w{i}") for i in range(4)], cfg)
    >>> rho, errs = fit_reset(m, [walk("h0"), walk("h1")], cfg)
    >>> sorted(errs), bool(errs[0.0] <= errs[0.01] + 0.5)
    ([0.0, 0.01], True)
    """
    if not held:
        return cfg.reset, {}
    step = max(1, int(np.ceil(len(held) / max(cfg.reset_fit_walks, 1))))
    walks = list(held)[::step][: cfg.reset_fit_walks]
    errs: dict[float, list[np.ndarray]] = {float(r): [] for r in cfg.reset_grid}
    base = replace(cfg, reset_fit=False, walk_pdr="none")
    for ti, tr in walks:
        sc, ex = ti.phone_scans(cfg.dedup)
        batch = model.wifi.batch([s[:2] for s in sc], exclude=ex) if sc else None
        d = model.wifi.sq_distance(batch) if batch is not None else None
        for r in errs:
            wp = walk_posteriors(model, ti, replace(base, reset=r), d)
            est, _ = point_estimates(wp.post, model.cells.xy, cfg.local_radius, cfg.point)
            errs[r].append(np.linalg.norm(_interp_xy(tr.way_t, wp.times, est) - tr.way_xy, axis=1))
    mean = {r: float(np.concatenate(v).mean()) for r, v in errs.items()}
    best = min(mean, key=lambda r: (round(mean[r], 6), r))
    return best, mean


def _reset_args(model: FloorModel, cfg: MallConfig, wifi_emis: np.ndarray) -> dict[str, Any]:
    """The decoders' reset keywords for one walk: rho (the floor's fitted one with
    ``reset_fit``) and where a reset lands (``reset_to``: None, uniform; or the bins' WiFi
    log-likelihoods, a bin without a scan all zeros: uniform too)."""
    if cfg.reset_to not in ("uniform", "wifi"):
        raise ValueError(f"MallConfig.reset_to must be 'uniform' or 'wifi', not {cfg.reset_to!r}")
    rho = model.reset if cfg.reset_fit and model.reset is not None else cfg.reset
    if rho == 0.0:
        return {}
    return {"reset": rho, "log_reset": wifi_emis if cfg.reset_to == "wifi" else None}


def fit_floor_magnetic(
    cells: RouteCells, train: Sequence[tuple[TraceInput, MallTrace]], cfg: MallConfig
) -> MagFingerprints:
    """The floor's magnetic fingerprints (every feature of
    :data:`~oil.matching.magnetic.FEATURES`) from the training walks' field averaged per
    ``cfg.bin_s`` bin, each bin placed at its centre by the walk's waypoints interpolated
    in time (the bins within the waypoints' span), as the WiFi scans are placed.

    Parameters
    ----------
    cells : RouteCells
        The floor's cells.
    train : sequence of (TraceInput, MallTrace)
        The training walks.
    cfg : MallConfig
        ``bin_s``, ``mag_bandwidth``, ``mag_prior_weight``, ``mag_calibrate``.

    Returns
    -------
    MagFingerprints
        Per-cell mean, spread and support.

    Examples
    --------
    >>> cells, walk = _example_corridor()  # no magnetometer in these walks
    >>> float(fit_floor_magnetic(cells, [walk("w0")], MallConfig()).weight.sum())
    0.0
    """
    xy, f, walk = [], [], []
    for i, (ti, tr) in enumerate(train):
        lo, hi = np.floor(tr.way_t[0] / cfg.bin_s), np.ceil(tr.way_t[-1] / cfg.bin_s)
        edges = np.arange(lo, hi + 1) * cfg.bin_s
        fb = ti.mag_bins(edges, FEATURES)
        mid = 0.5 * (edges[1:] + edges[:-1])
        ok = np.isfinite(fb).all(axis=1) & (mid >= tr.way_t[0]) & (mid <= tr.way_t[-1])
        xy.append(positions_at(mid[ok], *_survey_path(ti, tr, cfg)))
        f.append(fb[ok])
        walk.append(np.full(int(ok.sum()), i))
    xy_a = np.concatenate(xy) if xy else np.empty((0, 2))
    f_a = np.concatenate(f) if f else np.empty((0, len(FEATURES)))
    w_a = np.concatenate(walk) if walk else np.empty(0, int)
    fit = partial(
        fit_mag_fingerprints, cells, xy_a, features=FEATURES, bandwidth=cfg.mag_bandwidth,
        prior_weight=cfg.mag_prior_weight,
    )  # fmt: skip
    fp = fit(feats=f_a)
    if len(f_a):
        cell = _truth_cells(cells, xy_a)
        cnt = np.maximum(np.bincount(w_a, minlength=len(train)), 1)[:, None]
        for _ in range(cfg.mag_calibrate):  # each survey walk's mean offset, removed
            res = f_a - fp.mu[cell]
            off = np.stack([np.bincount(w_a, r, len(train)) for r in res.T], axis=1) / cnt
            f_a = f_a - off[w_a]
            fp = fit(feats=f_a)
    return fp


def _survey_path(ti: TraceInput, tr: MallTrace, cfg: MallConfig) -> tuple[np.ndarray, np.ndarray]:
    """A training walk's timed path: its steps through its waypoints (``survey_pdr``) or
    the straight lines between the waypoints."""
    if not cfg.survey_pdr:
        return tr.way_t, tr.way_xy
    return survey_path(tr.way_t, tr.way_xy, ti.steps.t, step_vectors(ti.steps, cfg.pdr))


def identify_floor(
    models: Sequence[FloorModel],
    ti: TraceInput,
    distances: list[np.ndarray] | None = None,
    *,
    dedup: bool = False,
) -> int:
    """Index of the floor whose fingerprints fit the walk's scans best (``distances``
    receives every floor's scan-to-cell squared distances, for :func:`track`).

    Parameters
    ----------
    models : sequence of FloorModel
        One per floor.
    ti : TraceInput
        The walk.
    distances : list, optional
        Appended with each floor's (S, N) squared distances.
    dedup : bool, default=False
        Score the scans of :meth:`TraceInput.phone_scans` with ``dedup`` (as
        :func:`track` with ``MallConfig.dedup`` enters them).

    Returns
    -------
    int
        The index in ``models``.

    Examples
    --------
    >>> from oil.motion.pdr import StepTrack
    >>> e = np.empty(0)
    >>> fp = lambda ap: CellFingerprints("F", (ap,), np.zeros((1, 2)), np.array([[50.0]]),
    ...                                  np.ones(1), 1.0)
    >>> models = [FloorModel("F", None, fp(ap), CellWiFiModel(fp(ap)), None) for ap in "ab"]
    >>> ti = TraceInput("w", 1.0, StepTrack(e, e), [(("b",), np.array([-50.0]), 0.5)])
    >>> identify_floor(models, ti)  # only the second floor knows AP b
    1
    """
    sc, ex = ti.phone_scans(dedup)
    scans = [(s[0], s[1]) for s in sc]
    wifi = [m.wifi for m in models]
    return int(np.argmin(floor_scores(wifi, scans, distances, exclude=ex)))


def track(
    model: FloorModel, ti: TraceInput, cfg: MallConfig, distances: np.ndarray | None = None
) -> TrackEstimate:
    """Decode one walk on one floor (smoothed, online, WiFi-only); ``distances`` are the
    scans' squared distances to the floor's cells if already computed.

    Parameters
    ----------
    model : FloorModel
        The floor's model.
    ti : TraceInput
        The walk.
    cfg : MallConfig
        ``bin_s``, ``pdr`` and ``local_radius``.
    distances : array (S, N), optional
        Precomputed squared distances (:func:`identify_floor`).

    Returns
    -------
    TrackEstimate
        The decoded walk.

    Examples
    --------
    A walk without steps: the fused track follows the WiFi along the corridor.

    >>> cells, walk = _example_corridor()  # 10 m corridor, 1 m/s walks; AP a fades, b grows
    >>> cfg = MallConfig(min_readings=1)
    >>> model = fit_floor(cells, [walk(f"w{i}") for i in range(4)], cfg)
    >>> est = track(model, walk("test")[0], cfg)
    >>> est.t[:3].tolist(), est.smoothed[[0, 4, 9], 0].round(1).tolist()
    ([1.0, 2.0, 3.0], [1.0, 5.0, 9.4])
    """
    wp = walk_posteriors(model, ti, cfg, distances)
    point = partial(point_estimates, xy=model.cells.xy, radius=cfg.local_radius, how=cfg.point)
    vec = step_vectors(ti.steps, cfg.pdr)
    (smooth, mass), (online, _) = point(wp.post), point(wp.alphas)
    return TrackEstimate(
        model.floor, wp.times, smooth, online, wp.wifi_t, wp.wifi_xy, wp.post.argmax(axis=1),
        ti.steps.t, np.cumsum(vec, axis=0), mass, wp.first_fix, cfg.ends_pdr,
    )  # fmt: skip


@dataclass(frozen=True, eq=False)
class WalkPosteriors:
    """One walk's HMM posteriors on one floor, before any point estimate.

    Parameters
    ----------
    times : array (T,)
        The time of each state (the end of its bin, s).
    post, alphas : array (T, N)
        Smoothed (forward-backward) and filtered (forward) posteriors over the cells.
    wifi_t, wifi_xy : array (S,), array (S, 2)
        The scans' times and WiFi-only positions.
    first_fix : int
        The first state with a WiFi emission.
    gain : complex
        The walk's PDR gain on the building's step vectors (``MallConfig.walk_pdr``: the
        EM's estimate or the bank's most likely hypothesis; 1 without).

    Examples
    --------
    >>> cells, walk = _example_corridor()  # 10 m corridor, 1 m/s walks; AP a fades, b grows
    >>> cfg = MallConfig(min_readings=1)
    >>> model = fit_floor(cells, [walk(f"w{i}") for i in range(4)], cfg)
    >>> wp = walk_posteriors(model, walk("test")[0], cfg)
    >>> wp.post.shape, wp.first_fix, float(wp.alphas[0].sum().round(6))
    ((10, 11), 0, 1.0)
    """

    times: np.ndarray
    post: np.ndarray
    alphas: np.ndarray
    wifi_t: np.ndarray
    wifi_xy: np.ndarray
    first_fix: int
    gain: complex = 1.0 + 0.0j


def walk_posteriors(
    model: FloorModel, ti: TraceInput, cfg: MallConfig, distances: np.ndarray | None = None
) -> WalkPosteriors:
    """The smoothed and filtered cell posteriors of one walk (the HMM of :func:`track`).

    Parameters
    ----------
    model : FloorModel
        The floor's model.
    ti : TraceInput
        The walk.
    cfg : MallConfig
        ``bin_s``, ``pdr`` and ``dedup``.
    distances : array (S, N), optional
        Precomputed squared distances (:func:`identify_floor`).

    Returns
    -------
    WalkPosteriors
        The posteriors per 1 s bin and the WiFi-only positions.

    Examples
    --------
    >>> cells, walk = _example_corridor()  # 10 m corridor, 1 m/s walks; AP a fades, b grows
    >>> cfg = MallConfig(min_readings=1)
    >>> model = fit_floor(cells, [walk(f"w{i}") for i in range(4)], cfg)
    >>> int(walk_posteriors(model, walk("test")[0], cfg).post[9].argmax())  # near x = 10 m
    9
    """
    n_bins = max(2, int(np.ceil(ti.duration / cfg.bin_s)))
    edges = np.arange(n_bins + 1) * cfg.bin_s
    times = edges[1:]  # state t is the position at the end of bin t
    disp = binned_displacement(ti.steps, edges, cfg.pdr)
    log_emis = np.zeros((n_bins, model.cells.n))
    scans, exclude = ti.phone_scans(cfg.dedup)
    wifi_t = np.array([s[2] for s in scans])
    wifi_xy = np.empty((0, 2))
    first_fix = 0
    if scans:
        batch = model.wifi.batch([s[:2] for s in scans], exclude=exclude)
        d = model.wifi.sq_distance(batch) if distances is None else distances
        heading = heading_at(ti.steps, wifi_t, cfg.heading_window)
        le = model.wifi.scan_emission(batch, d, heading)
        k = np.clip(np.rint(wifi_t / cfg.bin_s).astype(int) - 1, 0, n_bins - 1)
        np.add.at(log_emis, k, le)
        if cfg.reading_bins:  # each heard reading's share at its own bin
            own = [np.rint(h / cfg.bin_s).astype(int) - 1 for h in ti.phone_heard(cfg.dedup)]
            log_emis += model.wifi.reading_shift(
                [s[:2] for s in scans], own, k, n_bins, exclude=exclude
            )
        first_fix = int(k.min())
        wifi_xy = model.wifi.positions(d)
    # the transition into state t carries the steps of bin t (uniform prior at state 0)
    trans = [model.motion.transitions(d) for d in disp[1:]]
    log_prior = np.zeros(model.cells.n)
    emis_s = emis_o = log_emis
    if cfg.magnetic and model.magnetic is not None:
        if cfg.mag_weight_fit and model.mag_weight is not None:
            cfg = replace(cfg, mag_weight=model.mag_weight)
        if cfg.mag_offset == "em":
            off_s, off_o = _mag_offsets(model.magnetic, ti, edges, cfg, trans, log_emis)
            emis_s = log_emis + magnetic_emission(model.magnetic, ti, edges, cfg, offset=off_s)
            emis_o = log_emis + magnetic_emission(model.magnetic, ti, edges, cfg, offset=off_o)
        else:
            emis_s = emis_o = log_emis + magnetic_emission(model.magnetic, ti, edges, cfg)
    rk = _reset_args(model, cfg, log_emis)
    if cfg.walk_pdr == "bank":
        if rk:
            raise ValueError("MallConfig.reset is not combined with walk_pdr='bank'")
        post, alphas, gain = _pdr_bank(model, disp, emis_s, emis_o, cfg)
        return WalkPosteriors(times, post, alphas, wifi_t, wifi_xy, first_fix, gain)
    alphas, _ = forward(log_prior, trans, emis_o, **rk)
    if cfg.walk_pdr == "none":
        post = forward_backward(log_prior, trans, emis_s, **rk)
        return WalkPosteriors(times, post, alphas, wifi_t, wifi_xy, first_fix)
    post, gain = _pdr_em(model, disp, trans, emis_s, cfg, rk)
    return WalkPosteriors(times, post, alphas, wifi_t, wifi_xy, first_fix, gain)


def _check_walk_pdr(cfg: MallConfig) -> None:
    if cfg.walk_pdr not in ("none", "em", "soft_em", "bank"):
        raise ValueError(
            f"walk_pdr must be 'none', 'em', 'soft_em' or 'bank', not {cfg.walk_pdr!r}"
        )
    lo, hi = cfg.walk_stride_range
    if not 0 < lo <= 1 <= hi or cfg.walk_heading_range < 0 or cfg.walk_pdr_iters < 1:
        raise ValueError(
            "walk_stride_range must hold 1 within (0, inf), walk_heading_range >= 0, "
            "walk_pdr_iters >= 1"
        )


def scaled_displacement(disp: np.ndarray, gain: complex) -> np.ndarray:
    """(B, 2) per-bin displacements times a complex gain (a stride factor ``|g|`` and a
    heading rotation ``arg g``), the step vectors' form of :func:`~oil.motion.pdr.fit_pdr`.

    Parameters
    ----------
    disp : ndarray, shape (B, 2)
        Per-bin displacements (m).
    gain : complex
        The walk's gain: stride factor and heading rotation in one number.

    Returns
    -------
    ndarray, shape (B, 2)
        The displacements scaled and rotated.

    Examples
    --------
    >>> scaled_displacement(np.array([[1.0, 0.0], [0.0, 2.0]]), 1.5j).round(6).tolist()
    [[0.0, 1.5], [-3.0, 0.0]]
    """
    z = (disp[:, 0] + 1j * disp[:, 1]) * gain
    return np.column_stack([z.real, z.imag])


def path_gain(
    xy: np.ndarray,
    disp: np.ndarray,
    sigma2: np.ndarray,
    stride_range: tuple[float, float] = (0.85, 1.15),
    heading_range: float = 0.2,
    prior_sd: float | None = None,
) -> complex:
    """The M-step of hard EM (thesis §8.3.2, Eq. 8.12) for the walk's PDR gain: given a
    decoded path, the complex gain ``g`` maximising the step transitions' log-likelihood
    ``sum_t -|x_t - x_{t-1} - g d_t|^2 / 2 sigma_t^2`` (the weighted least squares
    ``g = sum w conj(d) dx / sum w |d|^2``, ``w = 1 / sigma^2``), its modulus clipped to
    ``stride_range`` and its angle to ``+-heading_range`` (the thesis's bounded ranges).

    Parameters
    ----------
    xy : array (T, 2)
        The decoded positions, one per state.
    disp : array (T, 2)
        The step displacement carried by each state's transition (row 0 unused).
    sigma2 : array (T,)
        Each transition's variance (row 0 unused).
    stride_range : (float, float)
        Bounds of ``|g|``.
    heading_range : float
        Bound of ``|arg g|`` (rad).
    prior_sd : float, optional
        A Gaussian prior ``-|g - 1|^2 / 2 prior_sd^2`` added: the MAP estimate
        ``(sum w conj(d) dx + 1 / sd^2) / (sum w |d|^2 + 1 / sd^2)``.

    Returns
    -------
    complex
        The gain (1 without any displacement).

    Examples
    --------
    A path 10 % longer than the steps and turned by 0.05 rad; then one turned too far:

    >>> d = np.c_[np.ones(6), np.zeros(6)]
    >>> g = 1.1 * np.exp(0.05j)
    >>> xy = np.cumsum(scaled_displacement(d, g), axis=0)
    >>> g = path_gain(xy, d, np.ones(6))
    >>> round(abs(g), 3), round(float(np.angle(g)), 3)
    (1.1, 0.05)
    >>> xy = np.cumsum(scaled_displacement(d, 1.1 * np.exp(0.5j)), axis=0)
    >>> round(float(np.angle(path_gain(xy, d, np.ones(6)))), 3)
    0.2
    """
    dx = np.diff(xy, axis=0)
    d, w = disp[1:], 1.0 / sigma2[1:]
    dz, zz = d[:, 0] + 1j * d[:, 1], dx[:, 0] + 1j * dx[:, 1]
    lam = 0.0 if prior_sd is None else 1.0 / prior_sd**2
    den = float(np.sum(w * np.abs(dz) ** 2)) + lam
    if den <= 0:
        return 1.0 + 0.0j
    g = (np.sum(w * np.conj(dz) * zz) + lam) / den
    mod = float(np.clip(abs(g), *stride_range))
    ang = float(np.clip(np.angle(g), -heading_range, heading_range))
    return complex(mod * np.exp(1j * ang))


def _sigma2(model: FloorModel, disp: np.ndarray) -> np.ndarray:
    p = model.motion.params
    return p.sigma0**2 + (p.sigma_per_m * np.hypot(disp[:, 0], disp[:, 1])) ** 2


def _pdr_em(
    model: FloorModel,
    disp: np.ndarray,
    trans: Sequence[Any],
    log_emis: np.ndarray,
    cfg: MallConfig,
    rk: dict[str, Any] | None = None,
) -> tuple[np.ndarray, complex]:
    """``walk_pdr="em"`` / ``"soft_em"``: the smoothed posterior after ``walk_pdr_iters``
    rounds of decoding (Viterbi path / smoothed mean path) and re-estimating the walk's
    gain from it (:func:`path_gain`), and that gain; ``rk`` the decoders' reset keywords."""
    rk = rk or {}
    _check_walk_pdr(cfg)
    log_prior = np.zeros(model.cells.n)
    xy, gain = model.cells.xy, 1.0 + 0.0j
    post = None
    for _ in range(cfg.walk_pdr_iters):
        if cfg.walk_pdr == "em":
            states = viterbi(log_prior, trans, log_emis, **rk).states
            if states[0] < 0:
                break
            path = xy[states]
        else:
            post = forward_backward(log_prior, trans, log_emis, **rk)
            path = post @ xy
        s2 = _sigma2(model, scaled_displacement(disp, gain))
        new = path_gain(
            path, disp, s2, cfg.walk_stride_range, cfg.walk_heading_range, cfg.walk_pdr_prior_sd
        )
        if abs(new - gain) < 1e-3 and post is not None:
            return post, gain
        gain = new
        trans = [model.motion.transitions(v) for v in scaled_displacement(disp, gain)[1:]]
    return forward_backward(log_prior, trans, log_emis, **rk), gain


def _forward_cumulative(
    log_prior: np.ndarray, trans: Sequence[Any], log_emis: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Filtered posteriors (T, N) and the log-likelihood so far, log p(z_{1:t}), per
    state (T,) (the scaled forward pass of :func:`oil.matching.decode.forward`)."""
    n_t, n = log_emis.shape
    alphas, cum = np.zeros((n_t, n)), np.full(n_t, -np.inf)
    top_e = log_emis.max(axis=1)
    ll = float(log_prior.max())
    pred = np.exp(log_prior - ll)
    for t in range(n_t):
        if t > 0:
            pred = trans[t - 1].prob_t @ alphas[t - 1]
        a = pred * np.exp(log_emis[t] - top_e[t])
        s = float(a.sum())
        if not s > 0:
            break  # no path: the rest stays at -inf
        alphas[t] = a / s
        ll += float(top_e[t]) + np.log(s)
        cum[t] = ll
    return alphas, cum


def _pdr_bank(
    model: FloorModel,
    disp: np.ndarray,
    emis_s: np.ndarray,
    emis_o: np.ndarray,
    cfg: MallConfig,
) -> tuple[np.ndarray, np.ndarray, complex]:
    """``walk_pdr="bank"``: each gain of the bank decoded forward; the transitions are
    unnormalised (Eqs. 8.4-8.5), so each bin's Gaussian normaliser ``-log(2 pi
    sigma_t^2)`` is added to a hypothesis's log-likelihood. Online: the filtered
    posteriors mixed by each gain's likelihood so far (uniform prior over the bank);
    smoothed: the forward-backward posteriors of the gains holding at least 1e-3 of the
    walk's likelihood, mixed by it. Returns (smoothed, filtered, the most likely gain)."""
    _check_walk_pdr(cfg)
    log_prior = np.zeros(model.cells.n)
    gains = [s * np.exp(1j * h) for s in cfg.walk_pdr_scales for h in cfg.walk_pdr_headings]
    alphas, cum, cum_s = [], [], []
    for g in gains:
        d = scaled_displacement(disp, g)
        trans = [model.motion.transitions(v) for v in d[1:]]
        a, c = _forward_cumulative(log_prior, trans, emis_o)
        norm = np.r_[0.0, np.cumsum(-np.log(2 * np.pi * _sigma2(model, d)[1:]))]
        alphas.append(a)
        cum.append(c + norm)
        if emis_s is not emis_o:  # mag_offset="em": the smoothed emissions' own likelihood
            cum_s.append(_forward_cumulative(log_prior, trans, emis_s)[1][-1] + norm[-1])
    ll = np.array(cum)  # (H, T)
    if cfg.walk_pdr_prior_sd is not None:  # the gains' prior around 1
        log_p = -(np.abs(np.array(gains) - 1.0) ** 2) / (2 * cfg.walk_pdr_prior_sd**2)
        ll = ll + log_p[:, None]
        cum_s = [c + lp for c, lp in zip(cum_s, log_p, strict=False)]
    w_on = _softmax_rows(ll.T)  # (T, H), causal
    online = np.einsum("th,htn->tn", w_on, np.array(alphas))
    del alphas
    w = _softmax_rows((np.array(cum_s) if cum_s else ll[:, -1])[None, :])[0]
    post = np.zeros_like(online)
    keep = np.flatnonzero(w >= 1e-3 * w.max())
    for h in keep:
        trans = [model.motion.transitions(v) for v in scaled_displacement(disp, gains[h])[1:]]
        post += w[h] / w[keep].sum() * forward_backward(log_prior, trans, emis_s)
    return post, online, complex(gains[int(np.argmax(w))])


def _softmax_rows(x: np.ndarray) -> np.ndarray:
    """Each row's exp normalised (rows of -inf alone: uniform)."""
    top = np.max(x, axis=1, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    e = np.exp(x - top)
    s = e.sum(axis=1, keepdims=True)
    return np.where(s > 0, e / np.where(s > 0, s, 1.0), 1.0 / x.shape[1])


def _mag_offsets(
    fp: MagFingerprints,
    ti: TraceInput,
    edges: np.ndarray,
    cfg: MallConfig,
    trans: Sequence[Any],
    log_emis: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``mag_offset="em"``: the walk's offset of each feature, one EM step. A first decode
    with the field as measured and the noise widened by ``mag_offset_sd`` gives the
    expected fingerprint per bin; the offset is the mean residual, shrunk towards 0 as
    a Gaussian prior of ``mag_offset_sd`` would (``sum r / (n + noise^2 / sd^2)``): one
    (k,) offset for the smoothed decode (every bin's residual, from the smoothed
    posteriors) and (B, k) causal ones for the online decode (the residuals so far, from
    the filtered posteriors)."""
    wide = replace(
        cfg, mag_offset="none", mag_noise=float(np.hypot(cfg.mag_noise, cfg.mag_offset_sd))
    )
    first = log_emis + magnetic_emission(fp, ti, edges, wide)
    log_prior = np.zeros(fp.n_cells)
    alphas, _ = forward(log_prior, trans, first)
    post = forward_backward(log_prior, trans, first)
    cols = [FEATURES.index(f) for f in cfg.mag_features]
    f, mu = ti.mag_bins(edges, cfg.mag_features), fp.mu[:, cols]
    ok = np.isfinite(f).all(axis=1)
    shrink = cfg.mag_noise**2 / cfg.mag_offset_sd**2 + 1.0  # a residual's variance / sd^2
    r_s = np.where(ok[:, None], f - post @ mu, 0.0)
    r_o = np.where(ok[:, None], f - alphas @ mu, 0.0)
    off_s = r_s.sum(axis=0) / (ok.sum() + shrink)
    off_o = np.cumsum(r_o, axis=0) / (np.cumsum(ok)[:, None] + shrink)
    return off_s, off_o


def magnetic_emission(
    fp: MagFingerprints,
    ti: TraceInput,
    edges: np.ndarray,
    cfg: MallConfig,
    offset: np.ndarray | None = None,
) -> np.ndarray:
    """(B, N) the magnetic log emission of a walk's bins (``cfg.mag_*``; zero rows where
    the bin has no sample).

    Parameters
    ----------
    fp : MagFingerprints
        The floor's magnetic fingerprints (every feature).
    ti : TraceInput
        The walk.
    edges : array (B + 1,)
        The HMM's bin edges (s).
    cfg : MallConfig
        ``mag_features``, ``mag_offset``, ``mag_noise``, ``mag_eps``, ``mag_weight``.
    offset : array (k,) or (B, k), optional
        Subtracted from the walk's features (``mag_offset="em"``).

    Returns
    -------
    array (B, N)
        Log emissions, up to a constant per bin.

    Examples
    --------
    >>> cells, walk = _example_corridor()  # no magnetometer: nothing to add
    >>> fp = fit_floor_magnetic(cells, [walk("w0")], MallConfig())
    >>> float(np.abs(magnetic_emission(fp, walk("t")[0], np.arange(11.0), MallConfig())).sum())
    0.0
    """
    cols = [FEATURES.index(f) for f in cfg.mag_features]
    sub = replace(
        fp, features=tuple(cfg.mag_features), mu=fp.mu[:, cols], spread=fp.spread[:, cols],
        floor_mean=fp.floor_mean[cols], floor_std=fp.floor_std[cols],
    )  # fmt: skip
    f = ti.mag_bins(edges, cfg.mag_features)
    if cfg.mag_offset == "running":
        f = remove_running_mean(f, sub.floor_mean)
    elif cfg.mag_offset not in ("none", "em"):
        raise ValueError(f"mag_offset must be 'none', 'running' or 'em', not {cfg.mag_offset!r}")
    if offset is not None:
        f = f - offset
    return mag_emission(sub, f, noise=cfg.mag_noise, eps=cfg.mag_eps, weight=cfg.mag_weight)


def point_estimates(
    post: np.ndarray, xy: np.ndarray, radius: float | None, how: str = "local_mean"
) -> tuple[np.ndarray, np.ndarray]:
    """(T, 2) point estimates of posteriors over cells and (T,) the posterior mass within
    ``radius`` of each (all of it with ``radius`` None).

    Parameters
    ----------
    post : array (T, N)
        Posteriors over the cells, one row per time.
    xy : array (N, 2)
        The cells' positions.
    radius : float or None
        The radius (m) around the mode; None: all cells.
    how : {"local_mean", "median", "map"}, default="local_mean"
        The mean over the cells within ``radius`` of each row's mode; the spatial median
        (:func:`spatial_median`); the mode's cell.

    Returns
    -------
    xy : array (T, 2)
        The point estimates.
    mass : array (T,)
        The posterior mass within ``radius`` of the mode (all of it for None).

    Examples
    --------
    >>> xy = np.array([[0.0, 0.0], [1.0, 0.0], [10.0, 0.0]])
    >>> post = np.array([[0.5, 0.5, 0.0], [0.0, 0.2, 0.8]])
    >>> [a.tolist() for a in point_estimates(post, xy, radius=2.0)]  # the far mode alone
    [[[0.5, 0.0], [10.0, 0.0]], [1.0, 0.8]]
    >>> point_estimates(post, xy, radius=None)[0].round(1).tolist()  # between the modes
    [[0.5, 0.0], [8.2, 0.0]]
    >>> point_estimates(post, xy, 2.0, how="map")[0].tolist()
    [[0.0, 0.0], [10.0, 0.0]]
    """
    if how not in ("local_mean", "median", "map"):
        raise ValueError(f"how must be 'local_mean', 'median' or 'map', not {how!r}")
    mode = xy[post.argmax(axis=1)]
    if radius is None:
        est, mass = post @ xy, post.sum(axis=1)
    else:
        near = ((xy[None, :, :] - mode[:, None, :]) ** 2).sum(axis=2) <= radius**2
        w = np.where(near, post, 0.0)
        mass = w.sum(axis=1)
        est = (w @ xy) / np.maximum(mass[:, None], 1e-300)
    if how == "median":
        return spatial_median(post, xy, start=est), mass
    if how == "map":
        return mode, mass
    return est, mass


def spatial_median(
    post: np.ndarray,
    xy: np.ndarray,
    *,
    start: np.ndarray | None = None,
    iters: int = 30,
    min_dist: float = 0.1,
) -> np.ndarray:
    """(T, 2) the spatial (geometric) median of each posterior row: the point of least
    expected Euclidean distance to the position (the Bayes estimate for the mean error,
    where the posterior mean is that for the mean *squared* error), by Weiszfeld's
    iteration, each cell's distance clamped at ``min_dist``.

    Parameters
    ----------
    post : array (T, N)
        Posteriors over the cells, one row per time (need not be normalised).
    xy : array (N, 2)
        The cells' positions.
    start : array (T, 2), optional
        Where the iteration starts (default: the posterior means).
    iters : int, default=30
        Weiszfeld iterations.
    min_dist : float, default=0.1
        Distances (m) below this count as this (a cell under the estimate).

    Returns
    -------
    array (T, 2)
        The medians.

    Examples
    --------
    Three cells on a line; 60 % of the mass on the last one: the median is that cell,
    where the mean falls between the modes.

    >>> xy = np.array([[0.0, 0.0], [1.0, 0.0], [10.0, 0.0]])
    >>> post = np.array([[0.2, 0.2, 0.6]])
    >>> spatial_median(post, xy).round().tolist(), (post @ xy).round(1).tolist()
    ([[10.0, 0.0]], [[6.2, 0.0]])
    """
    y = post @ xy / np.maximum(post.sum(axis=1, keepdims=True), 1e-300) if start is None else start
    keep = post > post.max(axis=1, keepdims=True) * 1e-8  # negligible cells left out
    for _ in range(iters):
        d = np.sqrt(((xy[None, :, :] - y[:, None, :]) ** 2).sum(axis=2))
        w = np.where(keep, post / np.maximum(d, min_dist), 0.0)
        y = (w @ xy) / np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
    return y


def _interp_xy(t: np.ndarray, src_t: np.ndarray, xy: np.ndarray) -> np.ndarray:
    return positions_at(t, src_t, xy)


def _hold_xy(t: np.ndarray, src_t: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Causal: the last estimate at or before each time (the first before any)."""
    k = np.clip(np.searchsorted(src_t, t, side="right") - 1, 0, len(src_t) - 1)
    return xy[k]


def waypoint_errors(est: TrackEstimate, tr: MallTrace) -> dict[str, np.ndarray]:
    """Errors (m) at the trace's waypoints: fused smoothed/online, WiFi-only smoothed/online.

    Parameters
    ----------
    est : TrackEstimate
        The decoded walk.
    tr : MallTrace
        The trace with its waypoints.

    Returns
    -------
    dict of str to array
        ``fused``, ``fused_online``, ``wifi`` and ``wifi_online`` errors per waypoint
        (NaN for WiFi-only without scans).

    Examples
    --------
    >>> cells, walk = _example_corridor()  # 10 m corridor, 1 m/s walks; AP a fades, b grows
    >>> cfg = MallConfig(min_readings=1)
    >>> model = fit_floor(cells, [walk(f"w{i}") for i in range(4)], cfg)
    >>> ti, tr = walk("test")
    >>> err = waypoint_errors(track(model, ti, cfg), tr)  # waypoints at x = 0 and 10 m
    >>> {k: v.round(1).tolist() for k, v in err.items()}
    {'fused': [1.0, 0.6], 'fused_online': [0.1, 0.6], 'wifi': [0.4, 0.4], 'wifi_online': [0.4, 0.4]}
    """
    wt, wxy = tr.way_t, tr.way_xy
    out = {"fused": est.smoothed_at(wt), "fused_online": est.online_at(wt)}
    if len(est.wifi_t):
        out["wifi"] = _interp_xy(wt, est.wifi_t, est.wifi_xy)
        out["wifi_online"] = _hold_xy(wt, est.wifi_t, est.wifi_xy)
    else:
        out["wifi"] = out["wifi_online"] = np.full_like(wxy, np.nan)
    return {k: np.linalg.norm(v - wxy, axis=1) for k, v in out.items()}


def summarize(errors: np.ndarray) -> dict[str, float]:
    """Mean, median and 90th percentile of the finite errors (m), rounded to mm.

    Parameters
    ----------
    errors : array
        Errors in metres (NaN: not placed, ignored).

    Returns
    -------
    dict of str to float
        ``mean_error_m``, ``median_error_m`` and ``p90_error_m`` (NaN without errors).

    Examples
    --------
    >>> summarize(np.array([1.0, 2.0, 3.0, np.nan]))
    {'mean_error_m': 2.0, 'median_error_m': 2.0, 'p90_error_m': 2.8}
    """
    e = errors[np.isfinite(errors)]
    if len(e) == 0:
        return {
            "mean_error_m": float("nan"),
            "median_error_m": float("nan"),
            "p90_error_m": float("nan"),
        }
    return {
        "mean_error_m": round(float(e.mean()), 3),
        "median_error_m": round(float(np.median(e)), 3),
        "p90_error_m": round(float(np.percentile(e, 90)), 3),
    }


def evaluate_mall(
    site_dir: str | Path,
    building: Building,
    net: RouteNetwork,
    *,
    floors: Sequence[str] | None = None,
    limit: int | None = None,
    cfg: MallConfig | None = None,
    cache_dir: str | Path | None = None,
    run_folds: Sequence[int] | None = None,
    progress: Callable[[int], None] | None = None,
    on_total: Callable[[int], None] | None = None,
    errors_out: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run the protocol of the module docstring: per floor, folds by trace; each test walk
    localized from its own IMU and WiFi, every model learned from the training folds.

    Parameters
    ----------
    site_dir : str or Path
        The site folder (``ilc/site1``: one folder of traces per floor).
    building : Building
        The site's floor plan (:func:`oil.floorplan.mall.load_mall_site`).
    net : RouteNetwork
        Its route network (the state space comes from it).
    floors : sequence of str, optional
        The floors to evaluate and to identify among (default: all of the site's).
    limit : int, optional
        At most this many traces a floor (the first in name order).
    cfg : MallConfig, optional
        The matcher's settings (default ``MallConfig()``).
    cache_dir : str or Path, optional
        Where parsed traces are cached as ``.npz``.
    run_folds : sequence of int, optional
        Test only these folds (each still trains on the others); default all.
    progress, on_total : callable, optional
        Called with 1 after each test walk; once with the number of test walks.
    errors_out : dict, optional
        Receives every waypoint error by estimator (``fused``, ``fused_online``, ``wifi``,
        ``wifi_online``) and, under ``per_floor``, each floor's ``fused`` and ``wifi``.

    Returns
    -------
    dict
        The JSON-able report: fused and WiFi-only figures, per floor, PDR fits, folds.

    Examples
    --------
    The folds are checked before any data is read:

    >>> evaluate_mall("no/such/site", None, None, run_folds=[5])
    Traceback (most recent call last):
    ...
    ValueError: run_folds must be non-empty, within 0..4: [5]
    >>> evaluate_mall(site_dir, building, net, floors=["F4"])["mean_error_m"]  # doctest: +SKIP
    3.70
    """
    cfg = cfg or MallConfig()
    mf = mall_folds(
        site_dir, building, net, cfg, floors=floors, limit=limit, cache_dir=cache_dir,
        run_folds=run_folds,
    )  # fmt: skip
    if on_total:
        on_total(sum(len(mf.test_walks(k)) for k in mf.folds))
    acc = _Tally(mf.floors)
    for k in mf.folds:
        models, fcfg = mf.fit(k, cfg, acc)
        for fi, _f, _i, pair in mf.test_walks(k):
            _test_walk(models, fi, pair, fcfg, acc)
            if progress:
                progress(1)
    cat = _pooled(acc, errors_out)
    n_test = {f: int(np.isin(mf.fold_of[f], mf.folds).sum()) for f in mf.floors}
    report = _report(cat, acc.floor_hit, acc.per_floor, n_test, acc.pdr_fits, cfg)
    report["folds_tested"] = mf.folds
    return report


@dataclass(frozen=True, eq=False)
class MallFolds:
    """The protocol's set-up shared by :func:`evaluate_mall` and the mall benches: the
    floors' walks, their fold of each walk (seeded permutation) and the floors' cells.

    Parameters
    ----------
    floors : list of str
        The floors evaluated and identified among.
    folds : list of int
        The folds to test.
    pairs : dict of str to list of (TraceInput, MallTrace)
        Each floor's walks, in name order.
    fold_of : dict of str to array
        Each floor's fold per walk.
    cells : dict of str to RouteCells
        Each floor's state cells.

    Examples
    --------
    >>> cells, walk = _example_corridor()
    >>> mf = MallFolds(["F1"], [0], {"F1": [walk(f"w{i}") for i in range(4)]},
    ...                {"F1": np.array([0, 1, 0, 1])}, {"F1": cells})
    >>> [len(mf.train(0)["F1"]), [(f, i) for _, f, i, _ in mf.test_walks(0)]]
    [2, [('F1', 0), ('F1', 2)]]
    >>> models, fcfg = mf.fit(0, MallConfig(min_readings=1))
    >>> [m.floor for m in models], fcfg.pdr.stride  # no steps: the stride is kept
    (['F1'], 0.66)
    """

    floors: list[str]
    folds: list[int]
    pairs: dict[str, list[tuple[TraceInput, MallTrace]]]
    fold_of: dict[str, np.ndarray]
    cells: dict[str, RouteCells]

    def train(self, k: int) -> dict[str, list[tuple[TraceInput, MallTrace]]]:
        """Each floor's training walks of fold ``k`` (the walks of the other folds)."""
        return {
            f: [p for p, g in zip(self.pairs[f], self.fold_of[f], strict=True) if g != k]
            for f in self.floors
        }

    def test_walks(self, k: int) -> list[tuple[int, str, int, tuple[TraceInput, MallTrace]]]:
        """Fold ``k``'s test walks as (floor index, floor, walk index, walk)."""
        return [
            (fi, f, int(i), self.pairs[f][i])
            for fi, f in enumerate(self.floors)
            for i in np.flatnonzero(self.fold_of[f] == k)
        ]

    def fit(
        self, k: int, cfg: MallConfig, acc: _Tally | None = None
    ) -> tuple[list[FloorModel], MallConfig]:
        """Fold ``k``'s floor models and ``cfg`` with the PDR fitted (:func:`_fit_fold`)."""
        return _fit_fold(self.pairs, self.fold_of, k, self.cells, cfg, acc or _Tally(self.floors))


def mall_folds(
    site_dir: str | Path,
    building: Building,
    net: RouteNetwork,
    cfg: MallConfig,
    *,
    floors: Sequence[str] | None = None,
    limit: int | None = None,
    cache_dir: str | Path | None = None,
    run_folds: Sequence[int] | None = None,
) -> MallFolds:
    """Load the walks and cells of the protocol (:func:`evaluate_mall`'s parameters).

    Parameters
    ----------
    site_dir : str or Path
        The site's folder of walks (one sub-folder per floor).
    building : Building
        The site's floor plan.
    net : RouteNetwork
        Its route network (the cells lie around it).
    cfg : MallConfig
        Folds, seed and cell settings.
    floors : sequence of str, optional
        The floors to load (default: every floor of the site).
    limit : int, optional
        At most this many walks a floor.
    cache_dir : str or Path, optional
        Where parsed walks are cached.
    run_folds : sequence of int, optional
        The folds to run (default: all).

    Returns
    -------
    MallFolds
        The walks, their folds (``cfg.folds``, ``cfg.seed``) and the cells.

    Examples
    --------
    >>> mall_folds("no/such/site", None, None, MallConfig(), run_folds=[7])
    Traceback (most recent call last):
    ...
    ValueError: run_folds must be non-empty, within 0..4: [7]
    """
    folds = _check_folds(run_folds, cfg.folds)
    names = list(floors) if floors else mall_floors(site_dir)
    pairs = _load_walks(site_dir, names, limit, cache_dir, cfg)
    fold_of = _fold_assignment(site_dir, pairs, cfg, limit)
    by_name = {fl.name: fl for fl in building.floors}
    cells = {f: floor_cells(net, by_name[f], cfg) for f in names}
    return MallFolds(names, folds, pairs, fold_of, cells)


def _fold_assignment(
    site_dir: str | Path,
    pairs: dict[str, list[tuple[TraceInput, MallTrace]]],
    cfg: MallConfig,
    limit: int | None,
) -> dict[str, np.ndarray]:
    """Each loaded floor's fold per walk, drawn as a run over every floor of the site draws
    it: one generator (``cfg.seed``) through the site's floors in name order, a floor not
    loaded taking as many draws as it has trace files (at most ``limit``). So a run on
    some floors, in any order, tests the same walks in each fold as the full run does
    (exactly so when every trace file of the floors left out is readable, as in ILC
    site1)."""
    rng = np.random.default_rng(cfg.seed)
    site = mall_floors(site_dir)
    fold_of = {}
    for f in site + sorted(set(pairs) - set(site)):
        if f in pairs:
            n = len(pairs[f])
        else:
            n = len(list((Path(site_dir) / f / "traces").glob("*.txt*")))
            n = n if limit is None else min(n, limit)
        perm = rng.permutation(n) % cfg.folds
        if f in pairs:
            fold_of[f] = perm
    return fold_of


def _load_walks(
    site_dir: str | Path,
    names: Sequence[str],
    limit: int | None,
    cache_dir: str | Path | None,
    cfg: MallConfig,
) -> dict[str, list[tuple[TraceInput, MallTrace]]]:
    """Each floor's traces with their matcher inputs, in name order."""
    traces = {f: list(iter_mall_traces(site_dir, f, limit, cache_dir)) for f in names}
    return {f: [(trace_input(tr, cfg), tr) for tr in traces[f]] for f in names}


def _pooled(acc: _Tally, errors_out: dict[str, Any] | None) -> dict[str, np.ndarray]:
    """The waypoint errors pooled by estimator; copied, with each floor's, to ``errors_out``."""
    cat = {k: np.concatenate(v) if v else np.empty(0) for k, v in acc.errs.items()}
    if errors_out is not None:
        errors_out.update(cat)
        errors_out["per_floor"] = {
            f: {k: np.concatenate(v) if v else np.empty(0) for k, v in d.items()}
            for f, d in acc.per_floor.items()
        }
    return cat


class _Tally:
    """What :func:`evaluate_mall` collects over the folds: waypoint errors by estimator
    and by floor, floor hits and the PDR fits."""

    def __init__(self, names: Sequence[str]) -> None:
        self.names = list(names)
        self.errs: dict[str, list[np.ndarray]] = {
            k: [] for k in ("fused", "fused_online", "wifi", "wifi_online")
        }
        self.per_floor: dict[str, dict[str, list[np.ndarray]]] = {
            f: {"fused": [], "wifi": []} for f in names
        }
        self.floor_hit: list[bool] = []
        self.pdr_fits: list[tuple[float, float]] = []


def _fit_fold(
    pairs: dict[str, list[tuple[TraceInput, MallTrace]]],
    fold_of: dict[str, np.ndarray],
    k: int,
    cells: dict[str, RouteCells],
    cfg: MallConfig,
    acc: _Tally,
) -> tuple[list[FloorModel], MallConfig]:
    """Fold ``k``'s models: the PDR stride / heading offset from every floor's training
    walks, then each floor's model (:func:`fit_floor`) from its own."""
    train = {f: [p for p, g in zip(pairs[f], fold_of[f], strict=True) if g != k] for f in pairs}
    all_train = [p for f in acc.names for p in train[f]]
    pdr = fit_pdr(
        [ti.steps for ti, _ in all_train],
        [(tr.way_t, tr.way_xy) for _, tr in all_train],
        cfg.pdr,
    )
    acc.pdr_fits.append((pdr.stride, pdr.heading_offset))
    fcfg = replace(cfg, pdr=pdr)
    return [fit_floor(cells[f], train[f], fcfg) for f in acc.names], fcfg


def _test_walk(
    models: Sequence[FloorModel],
    fi: int,
    pair: tuple[TraceInput, MallTrace],
    cfg: MallConfig,
    acc: _Tally,
) -> None:
    """One test walk of floor ``fi``: identify its floor, track it there, tally errors."""
    ti, tr = pair
    dists: list[np.ndarray] = []
    g = identify_floor(models, ti, dists, dedup=cfg.dedup)
    acc.floor_hit.append(g == fi)
    est = track(models[g], ti, cfg, dists[g] if dists[g].size else None)
    e = waypoint_errors(est, tr)
    for key, v in e.items():
        acc.errs[key].append(v)
    f = acc.names[fi]
    acc.per_floor[f]["fused"].append(e["fused"])
    acc.per_floor[f]["wifi"].append(e["wifi"])


def _check_folds(run_folds: Sequence[int] | None, n_folds: int) -> list[int]:
    """The folds to test (all by default), validated."""
    if run_folds is None:
        return list(range(n_folds))
    folds = sorted({int(k) for k in run_folds})
    if not folds or folds[0] < 0 or folds[-1] >= n_folds:
        raise ValueError(f"run_folds must be non-empty, within 0..{n_folds - 1}: {run_folds}")
    return folds


def _report(
    cat: dict[str, np.ndarray],
    floor_hit: list[bool],
    per_floor: dict[str, dict[str, list[np.ndarray]]],
    n_traces: dict[str, int],
    pdr_fits: list[tuple[float, float]],
    cfg: MallConfig,
) -> dict[str, Any]:
    """The JSON-able report of :func:`evaluate_mall`."""
    fused, wifi = summarize(cat["fused"]), summarize(cat["wifi"])
    hit = float(np.mean(floor_hit)) if floor_hit else float("nan")
    return {
        **fused,
        "floor_hit_trace": round(hit, 4),
        "online_mean_error_m": summarize(cat["fused_online"])["mean_error_m"],
        "online_median_error_m": summarize(cat["fused_online"])["median_error_m"],
        "wifi_only": {
            **wifi,
            "floor_hit_trace": round(hit, 4),
            "online_mean_error_m": summarize(cat["wifi_online"])["mean_error_m"],
            "online_median_error_m": summarize(cat["wifi_online"])["median_error_m"],
        },
        "per_floor": {
            f: {
                "traces": n_traces[f],
                "fused": summarize(np.concatenate(v["fused"])) if v["fused"] else {},
                "wifi_only": summarize(np.concatenate(v["wifi"])) if v["wifi"] else {},
            }
            for f, v in per_floor.items()
        },
        "n_traces": int(sum(n_traces.values())),
        "n_waypoints": int(len(cat["fused"])),
        "pdr_fits": [
            {"stride_m": round(s, 4), "heading_offset_rad": round(o, 4)} for s, o in pdr_fits
        ],
        "config": _config_dict(cfg),
    }


def _example_corridor() -> tuple[RouteCells, Callable[[str], tuple[TraceInput, MallTrace]]]:
    """The docstring examples' floor: 11 cells along a 10 m corridor, and a survey walk
    along it at 1 m/s (scans every second; AP ``a`` fades, AP ``b`` grows)."""
    from scipy import sparse

    from oil.motion.pdr import StepTrack

    xy, e, t = np.c_[np.arange(11.0), np.zeros(11)], np.empty(0), np.arange(0.5, 10.0)
    i = np.r_[0:10, 1:11]  # each cell linked to its neighbours
    adj = sparse.csr_matrix((np.ones(20, bool), (i, np.r_[1:11, 0:10])), shape=(11, 11))
    cells = RouteCells("F1", xy, np.zeros(11, int), xy[:, 0] / 10, np.full(11, "c"), adj, 1.0)

    def walk(name: str) -> tuple[TraceInput, MallTrace]:
        aps: tuple[str, ...] = ("a", "b")
        scans = [(aps, np.array([-30 - 5 * x, -80 + 5 * x]), float(x)) for x in t]
        z3, z4, zs = np.empty((0, 3)), np.empty((0, 4)), np.empty(0, object)
        way_t, way_xy = np.array([0.0, 10.0]), np.array([[0.0, 0.0], [10.0, 0.0]])
        tr = MallTrace(name, "F1", e, z3, e, z3, e, z4, e, zs, e, e, way_t, way_xy)
        return TraceInput(name, 10.0, StepTrack(e, e), scans), tr

    return cells, walk


def _config_dict(cfg: MallConfig) -> dict[str, Any]:
    return asdict(cfg)
