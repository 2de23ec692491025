"""Frame features (thesis §6.4, Table 6.1) over centred windows, and their 7-bin discretisation.

Frames are ``frame_s`` = 333 ms long (3 Hz, §6.2). Every Table 6.1 statistic is computed
over windows of 1, 2, 4, 8 and 16 frames centred on the frame (4, 8, 16 for the barometer
and the up-down pattern features, §6.4.1), on signals from :mod:`oil.motion.preprocess`.
A column is named ``<feature>@<window>``. Features whose sensor is missing are absent
(``NaN``) and produce no CRF attribute, so the labeller degrades instead of failing.

``feature_set="thesis"`` gives exactly the Table 6.1 list. ``"extended"`` adds features
that matter for a waist-worn phone (HAPT) and for postural transitions: the mean
gravity direction in device axes, the tilt change across the window, the spread and
asymmetry of the gravity-projected (vertical) and horizontal acceleration, the vertical
step-frequency spectrum, the mean angular speed and the pressure slope.

Discretisation (§6.4.3, :class:`Binner`): each continuous column is cut into 7 bins over
the 5th-95th percentile range of the training data — equal-width, or symmetric about
zero for signed quantities (yaw rate, azimuth and pressure changes) — and values beyond
the range fall in the end bins. ``extended_binning="quantile"`` gives the extended
(non-thesis) features equal-frequency bins instead (measured worse on HAPT, docs/motion.md).
Discrete features (counts, the high-low-high flag, the peak frequency) are used as they are.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from oil.motion.preprocess import PreprocessConfig, Preprocessed, lowpass, preprocess
from oil.motion.sensor_log import SensorLog

EQUAL, SYMMETRIC, DISCRETE, QUANTILE = "equal", "symmetric", "discrete", "quantile"
LOG = "log"  # equal-width bins of log1p(value): resolves small non-negative values
THESIS_FEATURES = frozenset(
    {
        "acc_range",
        "acc_var",
        "acc_dev",
        "acc_median",
        "acc_hlh",
        "acc_peakf",
        "acc_peakm",
        "yaw_mean",
        "yaw_maxpos",
        "yaw_minneg",
        "yaw_net",
        "gyro_over",
        "az_halfdiff",
        "acc_updown",
        "acc_downup",
        "pres_net",
        "pres_halfdiff",
    }
)


@dataclass(frozen=True)
class FeatureConfig:
    """Feature parameters; defaults follow Table 6.1 and §6.4.

    Attributes
    ----------
    frame_s : float
        Frame length in seconds (333 ms, 3 Hz labelling).
    windows, long_windows : tuple of int
        Window lengths in frames for the short-window features and for the barometer
        and up-down pattern features.
    n_bins : int
        Number of discretisation bins (at least 2).
    percentiles : tuple of float
        Percentile range of the training data that the bins span.
    acc_dev_threshold, gyro_threshold_deg, pattern_threshold, hlh_high, hlh_low : float
        Thresholds of the deviation count (m/s²), gyro activity (deg/s), up-down
        patterns and the high-low-high flag (m/s²).
    nfft : int
        FFT length of the spectral peak; ``band_hz`` (tuple of float) is its search band.
    feature_set : {"thesis", "extended"}
        Table 6.1 only, or with the extra posture and gait features.
    log_relative : bool
        Also compute features relative to the log's own gait (samples whose 2 s
        acceleration-magnitude std exceeds ``gait_std``, m/s²).
    posture_windows : tuple of int
        Extra longer windows for the orientation features only.
    extended_binning : {"equal", "quantile"}
        Binning of the non-thesis features.
    log_binned : tuple of str
        Base feature names binned on a ``log1p`` scale.
    rest_relative, rest_change : bool
        Orientation relative to the log's quiet frames, and orientation change between
        successive rest periods.
    rest_std, min_rest_s, max_transition_s : float
        Quiet-sample std (m/s²), shortest rest period (s) and longest movement between
        rests (s).
    preprocess : PreprocessConfig
        Filtering and resampling of the raw streams.

    Examples
    --------
    >>> FeatureConfig().windows
    (1, 2, 4, 8, 16)
    >>> FeatureConfig(feature_set="thesis").feature_set
    'thesis'
    """

    frame_s: float = 1.0 / 3.0  # 333 ms frames (§6.2)
    windows: tuple[int, ...] = (1, 2, 4, 8, 16)  # "1-16" features
    long_windows: tuple[int, ...] = (4, 8, 16)  # "4-16": barometer and pattern features
    n_bins: int = 7
    percentiles: tuple[float, float] = (5.0, 95.0)
    acc_dev_threshold: float = 0.1  # m/s², Table 6.1 note g
    gyro_threshold_deg: float = 10.0  # deg/s, note k (L1 norm)
    pattern_threshold: float = 0.5  # m/s² deviation of LPF-H magnitude for up/down patterns
    hlh_high: float = 1.5  # m/s² range of a "high" third (high-low-high pattern, note h)
    hlh_low: float = 0.6  # m/s² range of a "low" third
    nfft: int = 128  # 128-point FFT
    band_hz: tuple[float, float] = (0.5, 5.0)  # search band of the spectral peak
    feature_set: str = "extended"  # "thesis" (Table 6.1 only) or "extended"
    log_relative: bool = True  # extended: also features relative to the log's own gait
    gait_std: float = 1.0  # m/s², acc-magnitude std (2 s) above which a sample is "gait"
    posture_windows: tuple[int, ...] = ()  # extended: extra (longer) windows, orientation only
    extended_binning: str = "equal"  # non-thesis features: "equal" (7 equal bins) or "quantile"
    # base names binned on a log1p scale, e.g. ("rel_tilt", "tilt_change") (measured, docs)
    log_binned: tuple[str, ...] = ()
    # log-relative: orientation relative to the log's quiet upright frames (measured worse)
    rest_relative: bool = False
    rest_std: float = 0.15  # m/s², 2-s acc-magnitude std below which a sample is "quiet"
    rest_change: bool = True  # log-relative: orientation change between successive rests
    min_rest_s: float = 2.0  # shortest quiet run that counts as a rest period
    max_transition_s: float = 10.0  # longest movement between rests given the posture change
    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig)

    def __post_init__(self) -> None:
        if self.feature_set not in ("thesis", "extended"):
            raise ValueError(
                f"feature_set must be 'thesis' or 'extended', not {self.feature_set!r}"
            )
        if self.n_bins < 2:
            raise ValueError("n_bins must be >= 2")
        if not self.windows or not self.long_windows:
            raise ValueError("windows and long_windows must be non-empty")


@dataclass(frozen=True)
class FeatureTable:
    """Continuous/discrete feature values of one log: ``values`` (n_frames, n_cols).

    Attributes
    ----------
    names : tuple of str
        Column names, ``<feature>@<window>``.
    kinds : tuple of str
        Binning kind of each column (``"equal"``, ``"symmetric"``, ``"discrete"``,
        ``"quantile"`` or ``"log"``).
    values : numpy.ndarray
        Feature values, shape (n_frames, n_cols); ``NaN`` where a sensor is missing.
    frame_t : numpy.ndarray
        Frame centre times in seconds, shape (n_frames,).

    Examples
    --------
    >>> import numpy as np
    >>> FeatureTable(("a@1",), (EQUAL,), np.zeros((4, 1)), np.arange(4.0)).n_frames
    4
    """

    names: tuple[str, ...]
    kinds: tuple[str, ...]
    values: np.ndarray
    frame_t: np.ndarray  # frame centre times (s)

    @property
    def n_frames(self) -> int:
        return self.values.shape[0]


def frame_centres(log: SensorLog, frame_s: float = 1.0 / 3.0) -> np.ndarray:
    """Centre times of the log's frames: frame j spans ``t0 + [j, j+1) * frame_s``.

    Parameters
    ----------
    log : SensorLog
        The recording; only its start time and duration are used.
    frame_s : float
        Frame length in seconds.

    Returns
    -------
    numpy.ndarray
        Centre time (s) of each whole frame inside the log.

    Examples
    --------
    >>> import numpy as np
    >>> from oil.motion.sensor_log import SensorLog, Stream
    >>> t = np.arange(0, 1.0, 0.02)
    >>> frame_centres(SensorLog(Stream(t, np.zeros((len(t), 3))))).round(3).tolist()
    [0.167, 0.5]
    """
    n = int(np.floor(log.duration / frame_s + 1e-9))
    return log.t0 + (np.arange(n) + 0.5) * frame_s


def labels_at(t: np.ndarray, labels: np.ndarray, frame_t: np.ndarray) -> np.ndarray:
    """The label of the sample nearest each frame centre (labels given per sample).

    Parameters
    ----------
    t : numpy.ndarray
        Sorted sample times (s).
    labels : numpy.ndarray
        One label per sample of ``t``.
    frame_t : numpy.ndarray
        Frame centre times (s).

    Returns
    -------
    numpy.ndarray
        Object array with the label of the nearest sample for each frame.

    Examples
    --------
    >>> import numpy as np
    >>> labels_at(np.array([0.0, 1.0]), np.array(["a", "b"]), np.array([0.2, 0.9])).tolist()
    ['a', 'b']
    """
    idx = np.clip(np.searchsorted(t, frame_t), 0, len(t) - 1)
    prev = np.clip(idx - 1, 0, len(t) - 1)
    idx = np.where(np.abs(t[prev] - frame_t) < np.abs(t[idx] - frame_t), prev, idx)
    return np.asarray(labels, dtype=object)[idx]


class _Windows:
    """Gathers fixed-length centred sample windows of signals at frame centres."""

    def __init__(self, t: np.ndarray, rate: float, frame_t: np.ndarray, frame_s: float):
        self.centre = np.clip(np.searchsorted(t, frame_t), 0, len(t) - 1)
        self.rate = rate
        self.frame_s = frame_s
        self.n = len(t)

    def length(self, tau: int) -> int:
        return max(2, round(tau * self.frame_s * self.rate))

    def gather(self, x: np.ndarray, tau: int) -> np.ndarray:
        """(n_frames, W) windows of ``x``, edge-padded."""
        W = self.length(tau)
        pad = W
        xp = np.pad(x, (pad, pad), mode="edge")
        view = np.lib.stride_tricks.sliding_window_view(xp, W)
        return view[self.centre - W // 2 + pad]

    def window_sum(self, csum: np.ndarray, tau: int) -> np.ndarray:
        """Sum of a per-sample quantity over the window, from its cumulative sum."""
        W = self.length(tau)
        lo = np.clip(self.centre - W // 2, 0, self.n)
        hi = np.clip(lo + W, 0, self.n)
        return csum[hi] - csum[lo]


def _spectral_peak(
    win: np.ndarray, rate: float, nfft: int, band: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Peak frequency (Hz) and magnitude of the spectrum of each window row."""
    W = win.shape[1]
    n = max(nfft, 1 << int(np.ceil(np.log2(W))))
    x = (win - win.mean(axis=1, keepdims=True)) * np.hanning(W)
    spec = np.abs(np.fft.rfft(x, n=n, axis=1)) * (2.0 / max(W, 1))
    f = np.fft.rfftfreq(n, 1.0 / rate)
    band_m = (f >= band[0]) & (f <= band[1])
    if not band_m.any():
        return np.zeros(len(win)), np.zeros(len(win))
    sb = spec[:, band_m]
    k = np.argmax(sb, axis=1)
    return f[band_m][k], sb[np.arange(len(sb)), k]


def _pattern_events(
    x: np.ndarray, baseline: np.ndarray, thr: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample indicators of up-down (+ then -) and down-up transitions with hysteresis."""
    d = x - baseline
    s = np.where(d > thr, 1, np.where(d < -thr, -1, 0))
    idx = np.where(s != 0, np.arange(len(s)), 0)
    np.maximum.accumulate(idx, out=idx)
    held = s[idx]  # forward-filled state
    prev = np.concatenate([[0], held[:-1]])
    up_down = (prev == 1) & (held == -1)
    down_up = (prev == -1) & (held == 1)
    return up_down.astype(np.float64), down_up.astype(np.float64)


def _csum(x: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(x)])


def extract(
    log: SensorLog,
    cfg: FeatureConfig | None = None,
    pre: Preprocessed | None = None,
    hard_iron: np.ndarray | None = None,
) -> FeatureTable:
    """Table 6.1 features of every frame of ``log`` (``NaN`` where a sensor is missing).

    Parameters
    ----------
    log : SensorLog
        The recording.
    cfg : FeatureConfig, optional
        Feature parameters (defaults when omitted).
    pre : Preprocessed, optional
        Already preprocessed signals of ``log``, to skip preprocessing.
    hard_iron : numpy.ndarray, optional
        Magnetometer hard-iron offset (3,) to subtract when preprocessing.

    Returns
    -------
    FeatureTable
        One row per frame, one column per feature and window.

    Examples
    --------
    >>> import numpy as np
    >>> from oil.motion.sensor_log import SensorLog, Stream
    >>> t = np.arange(0, 10, 0.02)  # 10 s at 50 Hz, phone at rest, accelerometer only
    >>> tab = extract(SensorLog(Stream(t, np.tile([0.0, 0.0, 9.81], (len(t), 1)))))
    >>> tab.n_frames, "acc_var@16" in tab.names
    (29, True)
    >>> bool(np.isnan(tab.values[:, tab.names.index("yaw_mean@1")]).all())  # no gyroscope
    True
    """
    cfg = cfg or FeatureConfig()
    p = pre if pre is not None else preprocess(log, cfg.preprocess, hard_iron=hard_iron)
    frame_t = frame_centres(log, cfg.frame_s)
    nf = len(frame_t)
    win = _Windows(p.t, p.rate_hz, frame_t, cfg.frame_s)
    cols: list[tuple[str, str, np.ndarray]] = []

    def add(name: str, kind: str, v: np.ndarray) -> None:
        cols.append((name, kind, np.asarray(v, dtype=np.float64)))

    def nan() -> np.ndarray:
        return np.full(nf, np.nan)

    baseline = _lp_trend(p)
    ud, du = _pattern_events(p.acc_mag_h, baseline, cfg.pattern_threshold)
    ud_c, du_c = _csum(ud), _csum(du)
    rel = _gait_reference(p, cfg) if cfg.log_relative else None
    for tau in cfg.windows:
        _short_window(add, p, win, tau, cfg, nan)
        if cfg.feature_set == "extended":
            _extended(add, p, win, tau, cfg, nan)
            if cfg.log_relative:
                _relative(add, p, win, tau, rel, nan)
    if cfg.feature_set == "extended":
        _posture_windows(add, p, win, cfg, rel, nan)
    for tau in cfg.long_windows:
        _long_window(add, p, win, tau, cfg, nan, (ud_c, du_c))
    if cfg.feature_set == "extended" and cfg.log_relative:
        _relative_cadence(add, cols, cfg)
    if cfg.feature_set == "extended" and cfg.log_relative:
        _rest_features(add, p, win, cfg, rel)
    if cfg.extended_binning == "quantile":
        cols = _quantile_kinds(cols)
    if cfg.log_binned:
        logged = set(cfg.log_binned)
        cols = [(n, LOG if n.rsplit("@", 1)[0] in logged else k, v) for n, k, v in cols]
    names, kinds, vals = zip(*cols, strict=True) if cols else ((), (), ())
    values = np.stack(vals, axis=1) if vals else np.zeros((nf, 0))
    return FeatureTable(tuple(names), tuple(kinds), values, frame_t)


_Add = Callable[[str, str, np.ndarray], None]
_Nan = Callable[[], np.ndarray]


def _short_window(
    add: _Add,
    p: Preprocessed,
    win: _Windows,
    tau: int,
    cfg: FeatureConfig,
    nan: Callable[[], np.ndarray],
) -> None:
    """Table 6.1's short-window features: acceleration magnitude statistics, the
    high-low-high pattern, the spectral peak, yaw and gyro activity, the azimuth change."""
    a = win.gather(p.acc_mag, tau)
    mean_a = a.mean(axis=1, keepdims=True)
    add(f"acc_range@{tau}", EQUAL, np.ptp(a, axis=1))
    add(f"acc_var@{tau}", EQUAL, a.var(axis=1))
    add(f"acc_dev@{tau}", EQUAL, (np.abs(a - mean_a) > cfg.acc_dev_threshold).mean(axis=1))
    add(f"acc_median@{tau}", EQUAL, np.median(win.gather(p.acc_mag_h, tau), axis=1))
    # high-low-high pattern of the LPF magnitude's range over window thirds (note h)
    W = a.shape[1]
    th = max(1, W // 3)
    r1, r2, r3 = np.ptp(a[:, :th], 1), np.ptp(a[:, th : W - th], 1), np.ptp(a[:, W - th :], 1)
    add(
        f"acc_hlh@{tau}",
        DISCRETE,
        ((r1 > cfg.hlh_high) & (r3 > cfg.hlh_high) & (r2 < cfg.hlh_low)).astype(float),
    )
    pf, pm = _spectral_peak(win.gather(p.acc_mag, tau), p.rate_hz, cfg.nfft, cfg.band_hz)
    add(f"acc_peakf@{tau}", DISCRETE, np.round(pf / 0.5))
    add(f"acc_peakm@{tau}", EQUAL, pm)
    if p.yaw_h is not None and p.gyro_l1 is not None:  # (both from the gyroscope)
        y = win.gather(p.yaw_h, tau)
        add(f"yaw_mean@{tau}", SYMMETRIC, y.mean(axis=1))
        add(f"yaw_maxpos@{tau}", EQUAL, np.maximum(y, 0).max(axis=1))
        add(f"yaw_minneg@{tau}", EQUAL, np.minimum(y, 0).min(axis=1))
        add(f"yaw_net@{tau}", SYMMETRIC, y[:, -1] - y[:, 0])
        g = win.gather(p.gyro_l1, tau)
        add(f"gyro_over@{tau}", EQUAL, (g > np.deg2rad(cfg.gyro_threshold_deg)).mean(axis=1))
    else:
        for n_, k_ in (
            ("yaw_mean", SYMMETRIC),
            ("yaw_maxpos", EQUAL),
            ("yaw_minneg", EQUAL),
            ("yaw_net", SYMMETRIC),
            ("gyro_over", EQUAL),
        ):
            add(f"{n_}@{tau}", k_, nan())
    if p.azimuth is not None:
        z = win.gather(p.azimuth, tau)
        h = z.shape[1] // 2
        add(f"az_halfdiff@{tau}", SYMMETRIC, z[:, h:].mean(axis=1) - z[:, :h].mean(axis=1))
    else:
        add(f"az_halfdiff@{tau}", SYMMETRIC, nan())


def _posture_windows(
    add: _Add,
    p: Preprocessed,
    win: _Windows,
    cfg: FeatureConfig,
    rel: dict[str, Any] | None,
    nan: Callable[[], np.ndarray],
) -> None:
    """Extended: the mean up direction in device axes over each posture window."""
    for tau in cfg.posture_windows:
        for k, ax in enumerate("xyz"):
            add(f"up_{ax}@{tau}", EQUAL, win.gather(p.up[:, k], tau).mean(axis=1))
        if cfg.log_relative:
            _relative(add, p, win, tau, rel, nan)


def _long_window(
    add: _Add,
    p: Preprocessed,
    win: _Windows,
    tau: int,
    cfg: FeatureConfig,
    nan: Callable[[], np.ndarray],
    pattern_sums: tuple[np.ndarray, np.ndarray],
) -> None:
    """Table 6.1's long-window features: up-down / down-up pattern counts and the pressure
    change; extended: the vertical acceleration's spectral peak."""
    ud_c, du_c = pattern_sums
    add(f"acc_updown@{tau}", DISCRETE, np.minimum(win.window_sum(ud_c, tau), 6))
    add(f"acc_downup@{tau}", DISCRETE, np.minimum(win.window_sum(du_c, tau), 6))
    if p.pressure is not None:
        pr = win.gather(p.pressure, tau)
        h = pr.shape[1] // 2
        add(f"pres_net@{tau}", SYMMETRIC, pr[:, -1] - pr[:, 0])
        add(f"pres_halfdiff@{tau}", SYMMETRIC, pr[:, h:].mean(axis=1) - pr[:, :h].mean(axis=1))
    else:
        add(f"pres_net@{tau}", SYMMETRIC, nan())
        add(f"pres_halfdiff@{tau}", SYMMETRIC, nan())
    if cfg.feature_set == "extended":
        v = win.gather(p.acc_vert, tau)
        pf, pm = _spectral_peak(v, p.rate_hz, cfg.nfft, cfg.band_hz)
        add(f"vert_peakf@{tau}", DISCRETE, np.round(pf / 0.25))
        add(f"vert_peakm@{tau}", EQUAL, pm)


def _quantile_kinds(
    cols: list[tuple[str, str, np.ndarray]],
) -> list[tuple[str, str, np.ndarray]]:
    """Equal-frequency bins for the extended (non-thesis) continuous features."""
    return [
        (
            n,
            QUANTILE
            if (k == EQUAL or n.startswith("rel_up")) and n.rsplit("@", 1)[0] not in THESIS_FEATURES
            else k,
            v,
        )
        for n, k, v in cols
    ]


def _lp_trend(p: Preprocessed) -> np.ndarray:
    """Slow baseline of the acceleration magnitude (the local gravity magnitude)."""
    return lowpass(np.linalg.norm(p.acc, axis=1), p.rate_hz, 0.2)


def _extended(
    add: _Add, p: Preprocessed, win: _Windows, tau: int, cfg: FeatureConfig, nan: _Nan
) -> None:
    """Beyond Table 6.1: orientation, orientation change, vertical/horizontal dynamics."""
    for k, ax in enumerate("xyz"):
        add(f"up_{ax}@{tau}", EQUAL, win.gather(p.up[:, k], tau).mean(axis=1))
    u0 = win.gather(p.up[:, 0], tau)
    u1 = win.gather(p.up[:, 1], tau)
    u2 = win.gather(p.up[:, 2], tau)
    dot = u0[:, 0] * u0[:, -1] + u1[:, 0] * u1[:, -1] + u2[:, 0] * u2[:, -1]
    add(f"tilt_change@{tau}", EQUAL, np.degrees(np.arccos(np.clip(dot, -1, 1))))
    h = u0.shape[1] // 2
    for ax, u in zip(
        "xyz", (u0, u1, u2), strict=True
    ):  # signed posture change: which way it tilted
        add(f"up_{ax}_delta@{tau}", SYMMETRIC, u[:, h:].mean(axis=1) - u[:, :h].mean(axis=1))
    v = win.gather(p.acc_vert, tau)
    add(f"vert_std@{tau}", EQUAL, v.std(axis=1))
    add(f"vert_asym@{tau}", SYMMETRIC, v.max(axis=1) + v.min(axis=1))
    add(f"horiz_std@{tau}", EQUAL, win.gather(p.acc_horiz, tau).std(axis=1))
    if p.gyro_l1 is not None and p.gyro_tilt is not None:  # (both from the gyroscope)
        add(f"gyro_mean@{tau}", EQUAL, win.gather(p.gyro_l1, tau).mean(axis=1))
        add(f"gyro_tilt@{tau}", EQUAL, win.gather(p.gyro_tilt, tau).mean(axis=1))
    else:
        add(f"gyro_mean@{tau}", EQUAL, nan())
        add(f"gyro_tilt@{tau}", EQUAL, nan())


def _moving_std(x: np.ndarray, W: int) -> np.ndarray:
    """Std of ``x`` over a ``W``-sample window starting near each sample (cumulative sums)."""
    c1, c2 = _csum(x), _csum(x**2)
    lo = np.clip(np.arange(len(x)) - W // 2, 0, max(len(x) - W, 0))
    hi = np.minimum(lo + W, len(x))
    n = np.maximum(hi - lo, 1)
    m1 = (c1[hi] - c1[lo]) / n
    return np.sqrt(np.maximum((c2[hi] - c2[lo]) / n - m1**2, 0))


def _rest_relative(
    add: _Add, p: Preprocessed, win: _Windows, cfg: FeatureConfig, rel: dict[str, Any] | None
) -> None:
    """Orientation relative to the log's own quiet upright frames (per-log normalisation).

    Quiet samples (2-s std of the acceleration magnitude below ``rest_std``) within 60° of
    the gait 'up' (of the log's median quiet 'up' without gait) are the log's upright rest
    postures; the median of their 'up' is the reference. Sitting and standing lie on
    either side of it when a log holds both; a log without quiet frames gets ``NaN``.
    """
    names = [f"rest_{k}@{tau}" for tau in cfg.windows for k in ("tilt", "up_x", "up_y", "up_z")]
    nf = len(win.centre)
    quiet = _moving_std(p.acc_mag, max(2, int(2 * p.rate_hz))) < cfg.rest_std
    ref = None
    if quiet.sum() >= 5 * p.rate_hz:
        anchor = rel["up"] if rel is not None else np.median(p.up[quiet], axis=0)
        anchor = anchor / max(np.linalg.norm(anchor), 1e-9)
        upright = quiet & (p.up @ anchor > np.cos(np.radians(60.0)))
        if upright.sum() >= 5 * p.rate_hz:
            ref = np.median(p.up[upright], axis=0)
            ref /= max(np.linalg.norm(ref), 1e-9)
    if ref is None:
        for n_ in names:
            add(n_, EQUAL if "tilt" in n_ else SYMMETRIC, np.full(nf, np.nan))
        return
    d = p.up - ref
    ang = np.degrees(np.arccos(np.clip(p.up @ ref, -1, 1)))
    for tau in cfg.windows:
        add(f"rest_tilt@{tau}", EQUAL, win.gather(ang, tau).mean(axis=1))
        for k, ax in enumerate("xyz"):
            add(f"rest_up_{ax}@{tau}", SYMMETRIC, win.gather(d[:, k], tau).mean(axis=1))


def _rest_features(
    add: _Add, p: Preprocessed, win: _Windows, cfg: FeatureConfig, rel: dict[str, Any] | None
) -> None:
    """The optional rest-period features (per-log rest reference, posture change)."""
    if cfg.rest_relative:
        _rest_relative(add, p, win, cfg, rel)
    if cfg.rest_change:
        _rest_change(add, p, win, cfg)


def _rest_change(add: _Add, p: Preprocessed, win: _Windows, cfg: FeatureConfig) -> None:
    """Orientation change between successive rest periods (the posture a transition made).

    Rest periods are quiet runs (2-s acc-magnitude std below ``rest_std``) of at least
    ``min_rest_s``. Inside rest period ``r`` the feature is the change of the mean 'up'
    from period ``r-1`` to ``r``; between periods, the change from the last one to the
    next one. Sitting down and standing up tilt the pelvis in opposite directions, so the
    sign of the change says which way the posture went, whatever the absolute orientation.
    Movements longer than ``max_transition_s`` (walks) are not postural transitions: their
    frames get no value (a per-walk constant would only identify the log).
    """
    nf = len(win.centre)
    quiet = _moving_std(p.acc_mag, max(2, int(2 * p.rate_hz))) < cfg.rest_std
    m = np.concatenate([[False], quiet, [False]]).astype(np.int8)
    d = np.diff(m)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    keep = (ends - starts) >= cfg.min_rest_s * p.rate_hz
    starts, ends = starts[keep], ends[keep]
    names = ("rest_change_x", "rest_change_y", "rest_change_z", "rest_change")
    if len(starts) < 2:
        for n_ in names:
            add(f"{n_}@1", EQUAL if n_ == "rest_change" else SYMMETRIC, np.full(nf, np.nan))
        return
    cs = np.concatenate([np.zeros((1, 3)), np.cumsum(p.up, axis=0)])
    mean_up = (cs[ends] - cs[starts]) / (ends - starts)[:, None]
    mean_up /= np.maximum(np.linalg.norm(mean_up, axis=1, keepdims=True), 1e-9)
    i = win.centre
    k = np.searchsorted(starts, i, side="right") - 1
    inside = (k >= 0) & (i < ends[np.maximum(k, 0)])
    a = np.where(inside, k - 1, k)
    b = a + 1
    ok = (a >= 0) & (b < len(starts))
    gap = starts[np.clip(b, 0, len(starts) - 1)] - ends[np.clip(a, 0, len(starts) - 1)]
    ok &= inside | (gap <= cfg.max_transition_s * p.rate_hz)
    a_, b_ = np.clip(a, 0, len(starts) - 1), np.clip(b, 0, len(starts) - 1)
    delta = np.where(ok[:, None], mean_up[b_] - mean_up[a_], np.nan)
    cosang = np.clip(np.einsum("ij,ij->i", mean_up[a_], mean_up[b_]), -1, 1)
    for j, ax in enumerate("xyz"):
        add(f"rest_change_{ax}@1", SYMMETRIC, delta[:, j])
    add("rest_change@1", EQUAL, np.where(ok, np.degrees(np.arccos(cosang)), np.nan))


def _gait_reference(p: Preprocessed, cfg: FeatureConfig) -> dict[str, Any] | None:
    """The log's own upright-gait reference: median 'up' and vertical-acc std while in gait.

    Gait samples are found without labels (2-s std of the acceleration magnitude above
    ``gait_std``); features relative to them are invariant to how this person carries
    the phone and how vigorously they walk. ``None`` when the log has no gait.
    """
    W = max(2, int(2 * p.rate_hz))
    if len(p.acc_mag) < W:
        return None
    c1 = _csum(p.acc_mag)
    c2 = _csum(p.acc_mag**2)
    lo = np.clip(np.arange(len(p.acc_mag)) - W // 2, 0, len(p.acc_mag) - W)
    m1 = (c1[lo + W] - c1[lo]) / W
    sd = np.sqrt(np.maximum((c2[lo + W] - c2[lo]) / W - m1**2, 0))
    gait = sd > cfg.gait_std
    if gait.sum() < 5 * p.rate_hz:
        return None
    up = np.median(p.up[gait], axis=0)
    up /= max(np.linalg.norm(up), 1e-9)
    return {
        "up": up,
        "vert_std": float(np.std(p.acc_vert[gait])),
        "horiz_std": float(np.std(p.acc_horiz[gait])),
    }


def _relative(
    add: _Add, p: Preprocessed, win: _Windows, tau: int, rel: dict[str, Any] | None, nan: _Nan
) -> None:
    names = ("rel_tilt", "rel_up_x", "rel_up_y", "rel_up_z", "rel_vert_std", "rel_horiz_std")
    if rel is None:
        for n_ in names:
            add(f"{n_}@{tau}", SYMMETRIC if n_.startswith("rel_up") else EQUAL, nan())
        return
    d = p.up - rel["up"]
    cosang = np.clip(p.up @ rel["up"], -1, 1)
    add(f"rel_tilt@{tau}", EQUAL, np.degrees(win.gather(np.arccos(cosang), tau).mean(axis=1)))
    for k, ax in enumerate("xyz"):
        add(f"rel_up_{ax}@{tau}", SYMMETRIC, win.gather(d[:, k], tau).mean(axis=1))
    add(
        f"rel_vert_std@{tau}",
        EQUAL,
        win.gather(p.acc_vert, tau).std(axis=1) / max(rel["vert_std"], 1e-6),
    )
    add(
        f"rel_horiz_std@{tau}",
        EQUAL,
        win.gather(p.acc_horiz, tau).std(axis=1) / max(rel["horiz_std"], 1e-6),
    )


def _relative_cadence(
    add: _Add, cols: list[tuple[str, str, np.ndarray]], cfg: FeatureConfig
) -> None:
    """Spectral peak frequency relative to the log's median gait cadence."""
    d = {n: v for n, _, v in cols}
    tau_l = max(cfg.long_windows)
    pf = d.get(f"vert_peakf@{tau_l}")
    pm = d.get(f"vert_peakm@{tau_l}")
    for tau in cfg.long_windows:
        name = f"rel_cadence@{tau}"
        if pf is None or pm is None:
            add(name, EQUAL, np.full(len(cols[0][2]), np.nan))
            continue
        gait = pm > max(np.percentile(pm, 60), 0.3)
        if gait.sum() < 15:
            add(name, EQUAL, np.full(len(pf), np.nan))
            continue
        ref = np.median(pf[gait])
        add(name, EQUAL, d[f"vert_peakf@{tau}"] / max(ref, 1e-6))


@dataclass
class Binner:
    """7-bin discretisation from the training data's 5th-95th percentiles (§6.4.3).

    Kinds: ``equal`` (equal-width), ``symmetric`` (equal-width, symmetric about zero),
    ``log`` (equal-width on ``log1p``), ``quantile`` (equal-frequency), ``discrete`` (as is).

    Attributes
    ----------
    n_bins : int
        Number of bins per continuous column.
    percentiles : tuple of float
        Training-data percentile range the bins span; values beyond fall in the end bins.
    edges_ : dict of str to list of float
        Fitted inner bin edges per column name.
    kinds_ : dict of str to str
        Binning kind per column name, from the fitted tables.

    Examples
    --------
    >>> import numpy as np
    >>> tab = FeatureTable(("a@1",), (EQUAL,), np.arange(100.0)[:, None], np.arange(100.0))
    >>> Binner().fit([tab]).transform(tab)[[0, 50, 99], 0].tolist()
    [0, 3, 6]
    """

    n_bins: int = 7
    percentiles: tuple[float, float] = (5.0, 95.0)
    edges_: dict[str, list[float]] = field(default_factory=dict)
    kinds_: dict[str, str] = field(default_factory=dict)

    def fit(self, tables: list[FeatureTable]) -> Binner:
        names = tables[0].names
        for tab in tables:
            if tab.names != names:
                raise ValueError("feature tables have different columns")
        allv = np.concatenate([t.values for t in tables], axis=0)
        lo_p, hi_p = self.percentiles
        self.edges_, self.kinds_ = {}, {}
        for j, (name, kind) in enumerate(zip(names, tables[0].kinds, strict=True)):
            self.kinds_[name] = kind
            if kind == DISCRETE:
                continue
            col = allv[:, j]
            col = col[np.isfinite(col)]
            if col.size == 0:
                lo, hi = 0.0, 1.0
            else:
                lo, hi = np.percentile(col, [lo_p, hi_p])
            if kind == LOG:
                col = np.log1p(np.maximum(col, 0.0))
                lo, hi = np.percentile(col, [lo_p, hi_p]) if col.size else (0.0, 1.0)
            if kind == QUANTILE and col.size:
                q = np.linspace(0, 100, self.n_bins + 1)[1:-1]
                self.edges_[name] = np.percentile(col, q).tolist()
                continue
            if kind == SYMMETRIC:
                a = max(abs(lo), abs(hi), 1e-12)
                lo, hi = -a, a
            if hi <= lo:
                hi = lo + 1e-9
            self.edges_[name] = np.linspace(lo, hi, self.n_bins + 1)[1:-1].tolist()
        return self

    def transform(self, table: FeatureTable) -> np.ndarray:
        """Integer bins (n_frames, n_cols); ``-1`` where the value is missing."""
        out = np.full(table.values.shape, -1, dtype=np.int64)
        for j, name in enumerate(table.names):
            col = table.values[:, j]
            ok = np.isfinite(col)
            if name not in self.kinds_:
                continue
            if self.kinds_[name] == DISCRETE:
                out[ok, j] = col[ok].astype(np.int64)
            elif self.kinds_[name] == LOG:
                v = np.log1p(np.maximum(col[ok], 0.0))
                out[ok, j] = np.searchsorted(np.asarray(self.edges_[name]), v, side="right")
            else:
                out[ok, j] = np.searchsorted(np.asarray(self.edges_[name]), col[ok], side="right")
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "n_bins": self.n_bins,
            "percentiles": list(self.percentiles),
            "edges": self.edges_,
            "kinds": self.kinds_,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Binner:
        b = cls(int(d["n_bins"]), tuple(d["percentiles"]))
        b.edges_ = {k: list(v) for k, v in d["edges"].items()}
        b.kinds_ = dict(d["kinds"])
        return b


def attributes(names: tuple[str, ...], bins: np.ndarray) -> list[list[str]]:
    """CRF attribute strings ``name=bin`` per frame, plus the state-bias attribute.

    Parameters
    ----------
    names : tuple of str
        Column names of the binned table.
    bins : numpy.ndarray
        Integer bins, shape (n_frames, n_cols); a negative bin (missing value) gives no
        attribute.

    Returns
    -------
    list of list of str
        The attributes of each frame, ``"bias"`` first.

    Examples
    --------
    >>> import numpy as np
    >>> attributes(("a@1", "b@4"), np.array([[2, -1]]))
    [['bias', 'a@1=2']]
    """
    if bins.shape[1] == 0:
        return [["bias"] for _ in range(bins.shape[0])]
    strs = np.char.add(np.array([n + "=" for n in names])[None, :], bins.astype(str))
    ok = bins >= 0
    if ok.all():
        return [["bias", *row] for row in strs.tolist()]
    return [["bias", *r[m].tolist()] for r, m in zip(strs, ok, strict=True)]
