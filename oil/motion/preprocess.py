"""Preprocessing (thesis §6.4.2): low-pass filters, tilt, yaw rate, azimuth, pressure.

All filters are 3rd-order Butterworth low-passes (``scipy.signal.butter``, SOS form).
They run *causally* (``sosfilt``) by default, as on the device, so a streaming labeller
reproduces batch features exactly; ``zero_phase=True`` uses ``sosfiltfilt`` instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from oil.motion.sensor_log import SensorLog, Stream

GRAVITY = 9.80665


@dataclass(frozen=True)
class PreprocessConfig:
    """Filter parameters; defaults are the thesis's (§6.4.2).

    Attributes
    ----------
    order : int
        Butterworth filter order.
    noise_hz : float
        Cut-off (Hz) of the noise-only low-pass (LPF).
    trend_hz : float
        Cut-off (Hz) of the trend filter that gives gravity and tilt.
    heavy_hz : float
        Cut-off (Hz) of LPF-H, below the typical gait frequency.
    pressure_hz : float
        Cut-off (Hz) of the pressure smoothing.
    zero_phase : bool
        Filter forwards and backwards (offline) instead of causally (as on the device).

    Examples
    --------
    >>> PreprocessConfig().heavy_hz, PreprocessConfig(zero_phase=True).zero_phase
    (1.0, True)
    """

    order: int = 3  # 3rd-order Butterworth
    noise_hz: float = 3.0  # LPF: noise only (-3 dB)
    trend_hz: float = 0.2  # very low cut-off: slowly varying trend, tilt
    heavy_hz: float = 1.0  # LPF-H of Table 6.1: "below the typical gait frequency" (§6.4.3)
    pressure_hz: float = 0.2  # pressure smoothing
    zero_phase: bool = False


def lowpass(
    x: np.ndarray, rate_hz: float, cutoff_hz: float, order: int = 3, zero_phase: bool = False
) -> np.ndarray:
    """Butterworth low-pass along axis 0; initial state settled on the first sample.

    Parameters
    ----------
    x : numpy.ndarray
        Samples along axis 0 at a uniform rate.
    rate_hz : float
        Sampling rate (Hz).
    cutoff_hz : float
        -3 dB cut-off (Hz); at or near Nyquist the input is returned unfiltered.
    order : int
        Filter order.
    zero_phase : bool
        Use ``sosfiltfilt`` (no delay, not causal) instead of ``sosfilt``.

    Returns
    -------
    numpy.ndarray
        The filtered samples, same shape as ``x``.

    Examples
    --------
    >>> import numpy as np
    >>> step = np.r_[np.zeros(5), np.ones(45)]  # a unit step at 50 Hz
    >>> lowpass(step, 50.0, 3.0)[[0, 5, 10, 49]].round(3).tolist()
    [0.0, 0.005, 0.478, 1.0]
    """
    x = np.asarray(x, dtype=np.float64)
    nyq = 0.5 * rate_hz
    if cutoff_hz >= nyq * 0.99:
        return x.copy()
    sos = signal.butter(order, cutoff_hz / nyq, output="sos")
    if zero_phase:
        if x.shape[0] <= 3 * (2 * sos.shape[0] + 1):
            return x.copy()
        return signal.sosfiltfilt(sos, x, axis=0)
    zi = signal.sosfilt_zi(sos)  # (sections, 2)
    shape = (sos.shape[0], 2) + (1,) * (x.ndim - 1)
    zi = zi.reshape(shape) * x[:1]
    y, _ = signal.sosfilt(sos, x, axis=0, zi=zi)
    return y


def resample(s: Stream, t: np.ndarray) -> np.ndarray:
    """Linear interpolation of each column of ``s`` at times ``t`` (held at the ends).

    Parameters
    ----------
    s : Stream
        The stream to resample.
    t : numpy.ndarray
        Target times (s).

    Returns
    -------
    numpy.ndarray
        Values at ``t``, shape (len(t), k).

    Examples
    --------
    >>> import numpy as np
    >>> s = Stream(np.array([0.0, 1.0]), np.array([[0.0], [10.0]]))
    >>> resample(s, np.array([-1.0, 0.25, 2.0])).tolist()
    [[0.0], [2.5], [10.0]]
    """
    return np.stack([np.interp(t, s.t, s.values[:, j]) for j in range(s.values.shape[1])], axis=1)


def gravity_direction(acc: np.ndarray, rate_hz: float, cfg: PreprocessConfig) -> np.ndarray:
    """Unit 'up' vector in device axes from heavily filtered acceleration (tilt, §6.4.2).

    At rest the accelerometer measures +g along the upward axis, so the normalised
    trend of the acceleration is the direction cosines of 'up' in the device frame.

    Parameters
    ----------
    acc : numpy.ndarray
        Accelerometer samples (m/s²), shape (n, 3), at a uniform rate.
    rate_hz : float
        Sampling rate (Hz).
    cfg : PreprocessConfig
        Filter parameters (``trend_hz``, ``order``, ``zero_phase``).

    Returns
    -------
    numpy.ndarray
        Unit 'up' vectors in device axes, shape (n, 3).

    Examples
    --------
    >>> import numpy as np
    >>> acc = np.tile([0.0, 9.81, 0.0], (100, 1))  # phone upright, y axis up
    >>> gravity_direction(acc, 50.0, PreprocessConfig())[-1].round(3).tolist()
    [0.0, 1.0, 0.0]
    """
    g = lowpass(acc, rate_hz, cfg.trend_hz, cfg.order, cfg.zero_phase)
    n = np.linalg.norm(g, axis=1, keepdims=True)
    return g / np.maximum(n, 1e-9)


def tilt_angle(up: np.ndarray, axis: int = 2) -> np.ndarray:
    """Angle (rad) between the device ``axis`` and the upward direction.

    Parameters
    ----------
    up : numpy.ndarray
        Unit 'up' vectors in device axes, shape (n, 3).
    axis : int
        Device axis (0 x, 1 y, 2 z).

    Returns
    -------
    numpy.ndarray
        Tilt angles (rad), shape (n,).

    Examples
    --------
    >>> import numpy as np
    >>> tilt_angle(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])).round(3).tolist()
    [0.0, 1.571]
    """
    return np.arccos(np.clip(up[:, axis], -1.0, 1.0))


def yaw_rate(gyro: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Angular rate about the gravity axis (rad/s); positive = counter-clockwise = left.

    Parameters
    ----------
    gyro : numpy.ndarray
        Angular velocities in device axes (rad/s), shape (n, 3).
    up : numpy.ndarray
        Unit 'up' vectors in device axes, shape (n, 3).

    Returns
    -------
    numpy.ndarray
        Yaw rates (rad/s), shape (n,).

    Examples
    --------
    >>> import numpy as np
    >>> yaw_rate(np.array([[0.1, 0.0, 0.5]]), np.array([[0.0, 0.0, 1.0]])).tolist()
    [0.5]
    """
    return np.einsum("ij,ij->i", gyro, up)


def hard_iron_offset(mag: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares sphere fit (§6.4.2, [121]): offset ``b`` and field radius ``r``.

    Solves ``|m - b|² = r²`` linearly: ``2 m·b + (r² - |b|²) = |m|²``. Assumes the
    geomagnetic field magnitude constant and attributes the rest to the offset. Falls
    back to the mean-free solution when the orientations do not span 3-D well.

    Parameters
    ----------
    mag : numpy.ndarray
        Magnetometer samples (µT), shape (n, 3), over varied orientations.

    Returns
    -------
    offset : numpy.ndarray
        Hard-iron offset ``b`` (µT), shape (3,); zeros for the fallback.
    radius : float
        Field magnitude ``r`` (µT).

    Examples
    --------
    >>> import numpy as np
    >>> d = np.random.default_rng(0).normal(size=(50, 3))
    >>> m = 40.0 * d / np.linalg.norm(d, axis=1, keepdims=True) + [10.0, -5.0, 3.0]
    >>> b, r = hard_iron_offset(m)
    >>> b.round(3).tolist(), round(r, 3)
    ([10.0, -5.0, 3.0], 40.0)
    """
    m = np.asarray(mag, dtype=np.float64)
    A = np.hstack([2.0 * m, np.ones((len(m), 1))])
    y = (m**2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(A, y, rcond=None)
    b = sol[:3]
    r2 = sol[3] + b @ b
    sv = np.linalg.svd(m - m.mean(axis=0), compute_uv=False)
    if r2 <= 0 or len(m) < 10 or sv[-1] < 1e-3 * max(sv[0], 1e-12):
        return np.zeros(3), float(np.linalg.norm(m, axis=1).mean())
    return b, float(np.sqrt(r2))


def azimuth(mag: np.ndarray, up: np.ndarray, offset: np.ndarray | None = None) -> np.ndarray:
    """Compass azimuth (rad, unwrapped) of the device about the vertical.

    The field is hard-iron compensated, its horizontal component found by removing the
    projection on 'up', and the azimuth measured as the angle of a fixed device
    reference axis (y, or x when y is near vertical) against magnetic north, increasing
    counter-clockwise (left) like the yaw rate.

    Parameters
    ----------
    mag : numpy.ndarray
        Magnetometer samples in device axes (µT), shape (n, 3).
    up : numpy.ndarray
        Unit 'up' vectors in device axes, shape (n, 3).
    offset : numpy.ndarray, optional
        Hard-iron offset (3,) to subtract first.

    Returns
    -------
    numpy.ndarray
        Unwrapped azimuth (rad), shape (n,).

    Examples
    --------
    >>> import numpy as np
    >>> up = np.tile([0.0, 0.0, 1.0], (2, 1))  # phone flat
    >>> mag = np.array([[0.0, 30.0, -40.0], [30.0, 0.0, -40.0]])  # y north, then x north
    >>> (azimuth(mag, up) + 0.0).round(3).tolist()  # turned left by 90 degrees
    [0.0, 1.571]
    """
    m = mag - (offset if offset is not None else 0.0)
    h = m - np.einsum("ij,ij->i", m, up)[:, None] * up  # horizontal field = north dir
    ref = np.where((np.abs(up[:, 1]) < 0.9)[:, None], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0])
    fwd = ref - np.einsum("ij,ij->i", ref, up)[:, None] * up  # device heading, horizontal
    east = np.cross(h, up)  # ENU: north × up = east
    ang = np.arctan2(-np.einsum("ij,ij->i", fwd, east), np.einsum("ij,ij->i", fwd, h))
    return np.unwrap(ang)


@dataclass(frozen=True)
class Preprocessed:
    """Signals resampled on the accelerometer clock, ready for feature extraction.

    Attributes
    ----------
    t : numpy.ndarray
        Accelerometer sample times (s), shape (n,).
    rate_hz : float
        Median accelerometer rate (Hz).
    acc : numpy.ndarray
        Raw acceleration (m/s²), shape (n, 3).
    acc_mag, acc_mag_h : numpy.ndarray
        Acceleration magnitude after LPF and after LPF-H.
    up : numpy.ndarray
        Unit 'up' vector in device axes, shape (n, 3).
    acc_vert, acc_horiz : numpy.ndarray
        LPF acceleration along 'up' minus its trend, and the horizontal magnitude (m/s²).
    gyro_l1, gyro_tilt, yaw, yaw_h : numpy.ndarray or None
        LPF L1 norm of the angular velocity, rate about the horizontal axes, yaw rate,
        and the LPF-H yaw rate (rad/s); ``None`` without a gyroscope.
    azimuth : numpy.ndarray or None
        LPF-H compass azimuth (rad); ``None`` without a magnetometer.
    pressure : numpy.ndarray or None
        LPF pressure (Pa); ``None`` without a barometer.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 4, 0.02)
    >>> p = preprocess(SensorLog(Stream(t, np.tile([0.0, 0.0, 9.81], (len(t), 1)))))
    >>> round(p.rate_hz), p.up[-1].round(3).tolist(), p.yaw is None
    (50, [0.0, 0.0, 1.0], True)
    """

    t: np.ndarray
    rate_hz: float
    acc: np.ndarray  # (n,3) raw
    acc_mag: np.ndarray  # LPF (noise) magnitude
    acc_mag_h: np.ndarray  # LPF-H magnitude
    up: np.ndarray  # (n,3) unit 'up' in device axes
    acc_vert: np.ndarray  # LPF acceleration along 'up', minus its trend (m/s²)
    acc_horiz: np.ndarray  # LPF horizontal acceleration magnitude
    gyro_l1: np.ndarray | None  # LPF L1 norm of angular velocity (rad/s)
    gyro_tilt: np.ndarray | None  # LPF rate about horizontal axes (pitch/roll), rad/s
    yaw: np.ndarray | None  # LPF yaw rate (rad/s)
    yaw_h: np.ndarray | None  # LPF-H yaw rate
    azimuth: np.ndarray | None  # LPF-H compass azimuth (rad)
    pressure: np.ndarray | None  # LPF pressure (Pa), on the acc clock


def preprocess(
    log: SensorLog, cfg: PreprocessConfig | None = None, hard_iron: np.ndarray | None = None
) -> Preprocessed:
    """Run §6.4.2 on ``log``. Missing sensors give ``None`` signals.

    Parameters
    ----------
    log : SensorLog
        The recording; every stream is resampled on the accelerometer clock.
    cfg : PreprocessConfig, optional
        Filter parameters.
    hard_iron : numpy.ndarray, optional
        Magnetometer offset (3,); fitted to the log itself when omitted.

    Returns
    -------
    Preprocessed
        The filtered signals.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 4, 0.02)  # 4 s at rest, accelerometer and gyroscope
    >>> acc, gyro = np.tile([0.0, 0.0, 9.81], (len(t), 1)), np.zeros((len(t), 3))
    >>> p = preprocess(SensorLog(Stream(t, acc), gyro=Stream(t, gyro)))
    >>> round(float(p.acc_mag[-1]), 2), float(np.abs(p.yaw).max()), p.azimuth is None
    (9.81, 0.0, True)
    """
    cfg = cfg or PreprocessConfig()
    t = log.acc.t
    rate = log.acc.rate_hz
    acc = log.acc.values

    def lp(x: np.ndarray, hz: float) -> np.ndarray:
        return lowpass(x, rate, hz, cfg.order, cfg.zero_phase)

    acc_f = lp(acc, cfg.noise_hz)
    up = gravity_direction(acc, rate, cfg)
    mag_f = np.linalg.norm(acc_f, axis=1)
    mag_h = lp(np.linalg.norm(acc, axis=1), cfg.heavy_hz)
    vert_f = np.einsum("ij,ij->i", acc_f, up)
    vert_trend = lp(vert_f, cfg.trend_hz)
    acc_vert = vert_f - vert_trend
    horiz = np.linalg.norm(acc_f - vert_f[:, None] * up, axis=1)
    gyro_l1 = gyro_tilt = yaw = yaw_h = az = pres = None
    if log.gyro is not None:
        g = resample(log.gyro, t)
        g_f = lp(g, cfg.noise_hz)
        gyro_l1 = np.abs(g_f).sum(axis=1)
        yaw = yaw_rate(g_f, up)
        gyro_tilt = np.linalg.norm(g_f - yaw[:, None] * up, axis=1)
        yaw_h = lp(yaw, cfg.heavy_hz)
    if log.mag is not None:
        off = hard_iron if hard_iron is not None else hard_iron_offset(log.mag.values)[0]
        m = resample(log.mag, t)
        az = lp(azimuth(m, up, off), cfg.heavy_hz)
    if log.pressure is not None:
        p = resample(log.pressure, t)[:, 0] * 100.0
        pres = lp(p, cfg.pressure_hz)
    return Preprocessed(
        t, rate, acc, mag_f, mag_h, up, acc_vert, horiz, gyro_l1, gyro_tilt, yaw, yaw_h, az, pres
    )
