"""IMU simulator for the full motion vocabulary (thesis §6.1), with Table 5.1-like sensors.

A scenario is a list of :class:`Segment` (motion label, duration, parameters). The
simulator builds, at ``base_hz``, the world-frame kinematics of a pedestrian holding a
phone loosely in front — gait oscillations, heading changes for turns and U-turns,
height changes for stairs (with landing turns) and lift rides (acceleration pulses at
start and stop), body drops for sitting down and rises for standing up, arm reaches for
door opening and button pressing — and the phone's orientation (hold angle, hand
wobble, posture). Sensors then measure it in device axes:

- accelerometer: specific force ``Rᵀ(a + g ẑ)`` + bias + white noise (0.06 m/s² at rest);
- gyroscope: body rate from the orientation sequence + bias + random-walk drift + noise
  (0.4 °/s);
- magnetometer: geomagnetic field + position-dependent indoor disturbance + hard-iron
  offset + noise (1.2 µT);
- barometer: ``p0 - pa_per_floor/floor_h · z`` + slow weather drift + noise (1.7 Pa),
  i.e. about 50 Pa per floor (§6.4.3).

Rates follow Table 5.1 (100, 200, 20, 2 Hz). :func:`statistics` measures step frequency,
acceleration spread while walking and gyro/acc noise at rest, for comparison with HAPT
and the mall traces.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d

from oil.motion.labels import Motion
from oil.motion.sensor_log import SensorLog, Stream

G = 9.80665


@dataclass(frozen=True)
class ImuConfig:
    """Sensor and pedestrian parameters (noise levels from thesis Table 5.1).

    Attributes
    ----------
    base_hz : float
        Rate of the simulated kinematics (Hz).
    acc_hz, gyro_hz, mag_hz, baro_hz : float
        Sensor output rates (Hz).
    acc_noise, acc_bias : float
        Accelerometer white-noise std and per-axis bias std (m/s²).
    gyro_noise_deg, gyro_bias_deg, gyro_drift_deg : float
        Gyroscope noise and bias std (deg/s) and bias random walk (deg/s per sqrt(s)).
    mag_noise, hard_iron, mag_disturbance : float
        Magnetometer noise, hard-iron offset std and indoor disturbance amplitude (µT).
    earth_field : tuple of float
        Geomagnetic field, east-north-up (µT).
    baro_noise_pa, baro_drift_pa : float
        Barometer noise (Pa) and weather drift (Pa per sqrt(minute)).
    pa_per_floor, floor_h, p0_hpa : float
        Pressure drop per floor (Pa), floor height (m) and ground pressure (hPa).
    hold_pitch_deg : tuple of float
        Range of the phone's tilt when held in front (deg).
    wobble_deg : float
        Amplitude of the slow hand wobble (deg).
    step_hz, walk_amp : tuple of float
        Ranges of the step frequency (Hz) and vertical gait acceleration (m/s²), drawn
        per recording.
    speed : float
        Walking speed (m/s).

    Examples
    --------
    >>> ImuConfig().acc_hz, ImuConfig(baro_hz=1.0).baro_hz
    (100.0, 1.0)
    """

    base_hz: float = 200.0
    acc_hz: float = 100.0
    gyro_hz: float = 200.0
    mag_hz: float = 20.0
    baro_hz: float = 2.0
    acc_noise: float = 0.06  # m/s², std at rest
    acc_bias: float = 0.08  # m/s², per-axis bias std
    gyro_noise_deg: float = 0.4  # deg/s
    gyro_bias_deg: float = 0.5  # deg/s, per-axis bias std
    gyro_drift_deg: float = 0.01  # deg/s per sqrt(s), bias random walk
    mag_noise: float = 1.2  # µT
    hard_iron: float = 15.0  # µT, per-axis offset std
    mag_disturbance: float = 8.0  # µT, indoor disturbance amplitude
    earth_field: tuple[float, float, float] = (0.0, 22.0, -42.0)  # ENU µT
    baro_noise_pa: float = 1.7
    baro_drift_pa: float = 0.5  # Pa per sqrt(minute)
    pa_per_floor: float = 50.0
    floor_h: float = 3.5  # m
    p0_hpa: float = 1013.0
    hold_pitch_deg: tuple[float, float] = (10.0, 40.0)  # phone tilt when held in front
    wobble_deg: float = 1.2  # loosely held: slow hand wobble amplitude
    step_hz: tuple[float, float] = (1.7, 2.05)
    walk_amp: tuple[float, float] = (2.0, 3.4)  # m/s², vertical gait acceleration
    speed: float = 1.3  # m/s


@dataclass(frozen=True)
class Segment:
    """One piece of a scenario: a motion held for a duration.

    Parameters
    ----------
    label : str
        Motion label string (:mod:`oil.motion.labels`).
    duration : float
        Length (s).
    params : dict of str to float
        Motion-specific parameters (e.g. the turn angle), read by the simulator.

    Examples
    --------
    >>> Segment("Walking,LeftTurn,Flat", 2.0).duration
    2.0
    """

    label: str
    duration: float
    params: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class SimRecording:
    """A simulated recording with its ground truth.

    Parameters
    ----------
    log : SensorLog
        The accelerometer, gyroscope, magnetometer and barometer streams.
    sample_t : numpy.ndarray
        Accelerometer sample times (s).
    sample_labels : numpy.ndarray
        Motion label of each accelerometer sample.
    segments : tuple of tuple of (float, float, str)
        ``(start_s, end_s, label)`` of each scenario segment.

    Examples
    --------
    >>> walk = [Segment("Standing,Straight,Flat", 3.0), Segment("Walking,Straight,Flat", 8.0),
    ...         Segment("Standing,Straight,Flat", 3.0)]
    >>> rec = simulate(walk, seed=0)
    >>> rec.log.present, len(rec.sample_t) == len(rec.sample_labels), rec.segments[1]
    (('acc', 'gyro', 'mag', 'pressure'), True, (3.0, 11.0, 'Walking,Straight,Flat'))
    """

    log: SensorLog
    sample_t: np.ndarray  # acc clock
    sample_labels: np.ndarray
    segments: tuple[tuple[float, float, str], ...]  # (start_s, end_s, label)


# ---------------------------------------------------------------------------------------
# scenarios


def _lab(p: str, lat: str = "Straight", vertical: str = "Flat") -> str:
    return str(Motion(p, lat, vertical))


def random_scenario(
    rng: np.random.Generator, duration_s: float = 180.0, floor_h: float = 3.5
) -> list[Segment]:
    """A plausible indoor walk covering the whole vocabulary, about ``duration_s`` long.

    Walks alternate with episodes (turns, stairs, lifts, sitting, doors, buttons) until
    ``duration_s`` is reached; the last episode may overrun it.

    Parameters
    ----------
    rng : numpy.random.Generator
        Random source.
    duration_s : float
        Least total duration (s).
    floor_h : float
        Floor height (m), for stair and lift durations.

    Returns
    -------
    list of Segment
        The scenario, starting and ending with standing.

    Examples
    --------
    >>> import numpy as np
    >>> segs = random_scenario(np.random.default_rng(0), duration_s=20.0)
    >>> segs[0].label, segs[-1].label, sum(s.duration for s in segs) >= 20.0
    ('Standing,Straight,Flat', 'Standing,Straight,Flat', True)
    """
    segs: list[Segment] = [Segment(_lab("Standing"), rng.uniform(2, 4))]
    total = segs[0].duration
    floor = 0

    def add(s: Segment) -> None:
        nonlocal total
        segs.append(s)
        total += s.duration

    while total < duration_s:
        add(Segment(_lab("Walking"), rng.uniform(3, 10)))
        r = rng.random()
        side = "Left" if rng.random() < 0.5 else "Right"
        episode, floor = _episode(rng, r, side, floor, floor_h)
        for s in episode:
            add(s)
    add(Segment(_lab("Standing"), rng.uniform(2, 4)))
    return segs


def _episode(
    rng: np.random.Generator, r: float, side: str, floor: int, floor_h: float
) -> tuple[list[Segment], int]:
    """What follows a walk, picked by ``r`` in [0, 1): a turn, a U-turn, a door, stairs, a
    lift, sitting, turning on the spot, running or standing; (segments, floor afterwards)."""
    if r < 0.28:
        dur = rng.uniform(1.0, 2.0)
        return [
            Segment(_lab("Walking", f"{side}Turn"), dur, {"angle": rng.uniform(60, 110)})
        ], floor
    if r < 0.36:
        dur = rng.uniform(2.3, 3.5)
        return [
            Segment(_lab("Walking", f"{side}UTurn"), dur, {"angle": rng.uniform(160, 200)})
        ], floor
    if r < 0.46:
        return [
            Segment(_lab("Standing"), rng.uniform(0.7, 1.5)),
            Segment("DoorOpen", rng.uniform(1.3, 2.3)),
        ], floor
    if r < 0.58:
        return _stairs(rng, side, floor)
    if r < 0.70:
        return _elevator(rng, floor, floor_h)
    if r < 0.80:
        return [
            Segment(_lab("Standing"), rng.uniform(1, 2)),
            Segment(_lab("SittingDown"), rng.uniform(1.5, 2.5)),
            Segment(_lab("Sitting"), rng.uniform(5, 20)),
            Segment(_lab("StandingUp"), rng.uniform(1.5, 2.5)),
            Segment(_lab("Standing"), rng.uniform(1, 2)),
        ], floor
    if r < 0.88:
        before = Segment(_lab("Standing"), rng.uniform(1, 3))
        dur = rng.uniform(1.3, 2.2)
        turn = Segment(_lab("Standing", f"{side}Turn"), dur, {"angle": rng.uniform(60, 120)})
        return [before, turn, Segment(_lab("Standing"), rng.uniform(1, 3))], floor
    if r < 0.92:
        return [Segment(_lab("Running"), rng.uniform(3, 6))], floor
    return [Segment(_lab("Standing"), rng.uniform(2, 6))], floor


def _going_up(rng: np.random.Generator, floor: int) -> bool:
    """Up or down, drawn so that walks drift back towards the ground floor."""
    return bool(rng.random() < (0.5 if floor == 0 else 0.25 if floor > 0 else 0.75))


def _stairs(rng: np.random.Generator, side: str, floor: int) -> tuple[list[Segment], int]:
    """One or two storeys of stairs, each two half-flights around a landing turn."""
    up = _going_up(rng, floor)
    v = "StairUp" if up else "StairDown"
    segs: list[Segment] = []
    for _ in range(int(rng.integers(1, 3))):
        segs.append(Segment(_lab("Walking", vertical=v), rng.uniform(4, 7), {"floors": 0.5}))
        dur = rng.uniform(1.2, 2.0)
        angle = {"angle": rng.uniform(150, 190)}
        segs.append(Segment(_lab("Walking", f"{side}Turn", v), dur, angle))
        segs.append(Segment(_lab("Walking", vertical=v), rng.uniform(4, 7), {"floors": 0.5}))
        floor += 1 if up else -1
    return segs, floor


def _elevator(rng: np.random.Generator, floor: int, floor_h: float) -> tuple[list[Segment], int]:
    """A lift ride of one to three storeys: wait, press, wait, ride, step out."""
    up = _going_up(rng, floor)
    n = int(rng.integers(1, 4))
    segs = [
        Segment(_lab("Standing"), rng.uniform(1.0, 2.0)),
        Segment("ButtonPress", rng.uniform(0.8, 1.4)),
        Segment(_lab("Standing"), rng.uniform(3, 7)),
    ]
    v = "ElevatorUp" if up else "ElevatorDown"
    speed = rng.uniform(1.0, 1.6)
    ride = {"floors": n, "speed": speed}
    segs.append(Segment(_lab("Standing", vertical=v), n * floor_h / speed + 2.0, ride))
    segs.append(Segment(_lab("Standing"), rng.uniform(1.5, 3)))
    return segs, floor + (n if up else -n)


# ---------------------------------------------------------------------------------------
# kinematics


def _min_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-jerk position s(τ) and its second derivative d²s/dτ², τ in [0, 1]."""
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    dds = 60 * tau - 180 * tau**2 + 120 * tau**3
    return s, dds


def _smooth_noise(rng: np.random.Generator, n: int, hz: float, base_hz: float) -> np.ndarray:
    """Unit-std smooth noise band-limited to about ``hz`` (Gaussian-filtered white noise)."""
    sigma = base_hz / (2 * np.pi * max(hz, 1e-3))
    pad = int(4 * sigma) + 1
    y = gaussian_filter1d(rng.standard_normal(n + 2 * pad), sigma)[pad : pad + n]
    return y / max(y.std(), 1e-9)


def _rot(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """Device→world rotations R = Rz(yaw) Rx(pitch) Ry(roll), shape (n, 3, 3)."""
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    n = len(yaw)
    Rz = np.zeros((n, 3, 3))
    Rz[:, 0, 0] = cy
    Rz[:, 0, 1] = -sy
    Rz[:, 1, 0] = sy
    Rz[:, 1, 1] = cy
    Rz[:, 2, 2] = 1
    Rx = np.zeros((n, 3, 3))
    Rx[:, 0, 0] = 1
    Rx[:, 1, 1] = cp
    Rx[:, 1, 2] = -sp
    Rx[:, 2, 1] = sp
    Rx[:, 2, 2] = cp
    Ry = np.zeros((n, 3, 3))
    Ry[:, 0, 0] = cr
    Ry[:, 0, 2] = sr
    Ry[:, 1, 1] = 1
    Ry[:, 2, 0] = -sr
    Ry[:, 2, 2] = cr
    return Rz @ Rx @ Ry


@dataclass(slots=True)
class _Body:
    """Per-sample body signals of a scenario, filled segment by segment."""

    acc: np.ndarray  # linear acceleration in body axes (forward, left, up)
    yaw_rate: np.ndarray
    z: np.ndarray  # height (m)
    pitch_post: np.ndarray  # posture-related change in hold pitch
    arm: np.ndarray  # arm/hand accelerations in body axes (f, l, up)
    arm_rot: np.ndarray  # extra hand rotation (yaw, pitch, roll) rad
    gait_amp: np.ndarray
    z_level: float = 0.0
    posture: float = 0.0  # 0 standing, 1 sitting

    @classmethod
    def zeros(cls, n: int) -> _Body:
        return cls(
            np.zeros((n, 3)),
            np.zeros(n),
            np.zeros(n),
            np.zeros(n),
            np.zeros((n, 3)),
            np.zeros((n, 3)),
            np.zeros(n),
        )


@dataclass(frozen=True, slots=True)
class _Span:
    """One segment's samples ``a:b``: its motion, time from its start ``tt``, duration ``T``
    and normalised time ``tau``."""

    a: int
    b: int
    m: Motion
    seg: Segment
    tt: np.ndarray
    T: float
    tau: np.ndarray


def _gait(
    body: _Body, s: _Span, rng: np.random.Generator, fs: float, step_hz: float, walk_amp: float
) -> None:
    """Step accelerations while walking or running (faster/stronger on stairs), sway at rest."""
    a, b, m, tt = s.a, s.b, s.m, s.tt
    if m.principal in ("Walking", "Running"):
        hz, amp = step_hz, walk_amp
        if m.principal == "Running":
            hz, amp = step_hz * 1.45, walk_amp * 2.4
        if m.vertical == "StairUp":
            hz, amp = step_hz * 0.82, walk_amp * 1.15
        elif m.vertical == "StairDown":
            hz, amp = step_hz * 1.08, walk_amp * 1.35
        phase = 2 * np.pi * hz * tt + rng.uniform(0, 2 * np.pi)
        jit = 1 + 0.12 * _smooth_noise(rng, b - a, 0.5, fs)
        up = amp * jit * (np.sin(phase) + 0.3 * np.sin(2 * phase + 0.6))
        if m.vertical == "StairDown":  # heel impacts: sharper downward peaks
            up += 0.5 * amp * (np.maximum(np.sin(phase), 0) ** 4 - 0.25)
        fwd = 0.55 * amp * jit * np.sin(phase + np.pi / 2)
        lat = 0.35 * amp * np.sin(phase / 2)
        body.acc[a:b] = np.stack([fwd, lat, up], axis=1)
        body.gait_amp[a:b] = 1.0
    elif m.principal in ("Standing", "Sitting"):
        sway = 0.05 if m.principal == "Standing" else 0.012
        body.acc[a:b] = sway * np.stack([_smooth_noise(rng, b - a, 0.7, fs) for _ in range(3)], 1)


def _turn(body: _Body, s: _Span) -> None:
    """A turn's yaw rate: a raised-cosine profile integrating to the turn's angle."""
    a, b, m = s.a, s.b, s.m
    if not m.is_turn or m.lateral is None:
        return
    ang = np.deg2rad(s.seg.params.get("angle", 180 if "UTurn" in m.lateral else 90))
    sign = 1.0 if m.lateral.startswith("Left") else -1.0
    body.yaw_rate[a:b] = sign * ang * (1 - np.cos(2 * np.pi * s.tau)) / s.T
    if m.principal == "Standing":  # turning on the spot: shuffling steps
        body.acc[a:b, 2] += 0.5 * np.sin(2 * np.pi * 1.5 * s.tt) * np.sin(np.pi * s.tau)


def _vertical(body: _Body, s: _Span, cfg: ImuConfig, fs: float) -> None:
    """Height over stairs (linear) and lifts (minimum-jerk ramps, with the vertical
    acceleration they cause); level elsewhere."""
    a, b, m, tt, T, tau = s.a, s.b, s.m, s.tt, s.T, s.tau
    if m.vertical in ("StairUp", "StairDown"):
        sgn = 1.0 if m.vertical == "StairUp" else -1.0
        dz = sgn * s.seg.params.get("floors", 0.5) * cfg.floor_h
        if m.lateral != "Straight":
            dz = sgn * 0.1 * cfg.floor_h  # a few steps while turning on the landing
        body.z[a:b] = body.z_level + dz * tau
        body.z_level += dz
    elif m.vertical in ("ElevatorUp", "ElevatorDown"):
        sgn = 1.0 if m.vertical == "ElevatorUp" else -1.0
        D = s.seg.params.get("floors", 1) * cfg.floor_h
        ta = min(1.8, T / 3)
        v = D / max(T - ta, 1e-3)
        # velocity: smooth ramp up over ta, cruise, smooth ramp down over ta
        ramp_up = np.clip(tt / ta, 0, 1)
        ramp_dn = np.clip((T - tt) / ta, 0, 1)
        vel = v * np.minimum(_min_jerk(ramp_up)[0], _min_jerk(ramp_dn)[0])
        zz = np.concatenate([[0.0], np.cumsum(vel[:-1]) / fs])
        body.z[a:b] = body.z_level + sgn * zz * (D / max(zz[-1], 1e-9))
        body.z_level += sgn * D
        body.acc[a:b, 2] += sgn * np.gradient(vel, 1 / fs)
    else:
        body.z[a:b] = body.z_level


def _posture(body: _Body, s: _Span, pitch_sit: float) -> None:
    """Sitting down and standing up: the drop, the lean and the hold pitch they change."""
    a, b, m, T, tau = s.a, s.b, s.m, s.T, s.tau
    if m.principal not in ("SittingDown", "StandingUp"):
        body.pitch_post[a:b] = pitch_sit * body.posture
        return
    sm, dds = _min_jerk(tau)
    sgn = -1.0 if m.principal == "SittingDown" else 1.0
    drop = 0.45
    body.acc[a:b, 2] += sgn * drop * dds / T**2
    # leaning forward and back: a forward surge, then back
    body.acc[a:b, 0] += 0.8 * np.sin(2 * np.pi * tau) * (1 if sgn < 0 else -1)
    target = 1.0 if m.principal == "SittingDown" else 0.0
    body.pitch_post[a:b] = pitch_sit * (body.posture + (target - body.posture) * sm)
    body.pitch_post[a:b] += np.deg2rad(12) * np.sin(np.pi * tau)  # lean
    body.posture = target


def _auxiliary(body: _Body, s: _Span) -> None:
    """Door opening (reach, grab, pull: a body twist and a hand roll) and button presses."""
    a, b, tau = s.a, s.b, s.tau
    w = np.sin(np.pi * tau) ** 2
    if s.m.auxiliary == "DoorOpen":
        body.arm[a:b, 0] = 2.2 * np.sin(2 * np.pi * tau) * np.sin(np.pi * tau)
        body.arm[a:b, 1] = 1.4 * np.sin(4 * np.pi * tau) * w
        body.arm_rot[a:b, 0] = np.deg2rad(22) * np.sin(2 * np.pi * tau) * w
        body.arm_rot[a:b, 2] = np.deg2rad(15) * w
    elif s.m.auxiliary == "ButtonPress":
        body.arm[a:b, 0] = 1.6 * np.sin(2 * np.pi * tau) * w
        body.arm[a:b, 2] = 0.6 * np.sin(4 * np.pi * tau) * w
        body.arm_rot[a:b, 1] = np.deg2rad(14) * w


def _orientation(
    body: _Body,
    rng: np.random.Generator,
    cfg: ImuConfig,
    t: np.ndarray,
    step_hz: float,
    pitch_sit: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Heading and device→world rotations: the turns, a loosely held phone's wobble (also
    gait-coupled), posture and hand movements on top of the hold pitch."""
    fs = cfg.base_hz
    n = len(t)
    heading = np.cumsum(body.yaw_rate) / fs + rng.uniform(0, 2 * np.pi)
    rest_w = np.where(body.pitch_post > 0.5 * pitch_sit, 0.4, 1.0)  # arms rest while seated
    wob = (
        np.deg2rad(cfg.wobble_deg)
        * rest_w[:, None]
        * np.stack([_smooth_noise(rng, n, 0.4, fs) for _ in range(3)], 1)
    )
    gait_phase = 2 * np.pi * step_hz * t
    wob[:, 1] += np.deg2rad(2.0) * body.gait_amp * np.sin(gait_phase)
    wob[:, 2] += np.deg2rad(2.5) * body.gait_amp * np.sin(gait_phase / 2)
    hold = np.deg2rad(rng.uniform(*cfg.hold_pitch_deg))
    R = _rot(
        heading + wob[:, 0] + body.arm_rot[:, 0],
        hold + body.pitch_post + wob[:, 1] + body.arm_rot[:, 1],
        wob[:, 2] + body.arm_rot[:, 2],
    )
    return heading, R


def _device_signals(
    body: _Body, heading: np.ndarray, R: np.ndarray, rng: np.random.Generator, cfg: ImuConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Noise-free specific force, angular velocity and magnetic field in device axes (the
    field disturbed by a random smooth pattern over the walked path)."""
    fs = cfg.base_hz
    ch, sh = np.cos(heading), np.sin(heading)
    acc = body.acc + body.arm
    # forward = (-sin ψ, cos ψ), left = (-cos ψ, -sin ψ): the device y axis at zero pitch
    a_world = np.stack(
        [-sh * acc[:, 0] - ch * acc[:, 1], ch * acc[:, 0] - sh * acc[:, 1], acc[:, 2]], axis=1
    )
    f_dev = np.einsum("nji,nj->ni", R, a_world + np.array([0, 0, G]))
    # body angular velocity in device axes from consecutive orientations
    dR = np.einsum("nji,njk->nik", R[:-1], R[1:])  # R_k^T R_{k+1}
    w = np.stack(
        [dR[:, 2, 1] - dR[:, 1, 2], dR[:, 0, 2] - dR[:, 2, 0], dR[:, 1, 0] - dR[:, 0, 1]], 1
    ) * (fs / 2)
    w = np.vstack([w, w[-1:]])
    pos = np.cumsum(np.stack([-sh, ch], 1) * (body.gait_amp * cfg.speed)[:, None], axis=0) / fs
    kvec = rng.normal(0, 2 * np.pi / 6.0, size=(4, 2))
    amps = rng.normal(0, cfg.mag_disturbance / 2, size=(4, 3))
    ph = rng.uniform(0, 2 * np.pi, 4)
    B = np.array(cfg.earth_field) + np.sin(pos @ kvec.T + ph) @ amps
    return f_dev, w, np.einsum("nji,nj->ni", R, B)


def _sensor_log(
    t: np.ndarray,
    signals: tuple[np.ndarray, np.ndarray, np.ndarray],
    z: np.ndarray,
    rng: np.random.Generator,
    cfg: ImuConfig,
    seed: int,
) -> tuple[SensorLog, np.ndarray]:
    """Sample each sensor at its rate with its bias, drift and noise; also the accelerometer
    sample indices (the label times)."""
    f_dev, w, m_dev = signals
    fs, n = cfg.base_hz, len(t)

    def pick(hz: float) -> np.ndarray:
        step = max(1, round(fs / hz))
        return np.arange(0, n, step)

    ia, ig, im, ib = pick(cfg.acc_hz), pick(cfg.gyro_hz), pick(cfg.mag_hz), pick(cfg.baro_hz)
    acc = f_dev[ia] + rng.normal(0, cfg.acc_bias, 3) + rng.normal(0, cfg.acc_noise, (len(ia), 3))
    gb = np.deg2rad(cfg.gyro_bias_deg) * rng.standard_normal(3)
    drift = (
        np.cumsum(rng.standard_normal((len(ig), 3)), 0)
        * np.deg2rad(cfg.gyro_drift_deg)
        / np.sqrt(cfg.gyro_hz)
    )
    gyro = w[ig] + gb + drift + np.deg2rad(cfg.gyro_noise_deg) * rng.standard_normal((len(ig), 3))
    mag = m_dev[im] + rng.normal(0, cfg.hard_iron, 3) + rng.normal(0, cfg.mag_noise, (len(im), 3))
    pa_per_m = cfg.pa_per_floor / cfg.floor_h
    weather = (
        np.cumsum(rng.standard_normal(len(ib))) * cfg.baro_drift_pa / np.sqrt(60 * cfg.baro_hz)
    )
    pres = cfg.p0_hpa * 100 - pa_per_m * z[ib] + weather + rng.normal(0, cfg.baro_noise_pa, len(ib))
    log = SensorLog(
        Stream(t[ia], acc),
        Stream(t[ig], gyro),
        Stream(t[im], mag),
        Stream(t[ib], pres[:, None] / 100.0),
        meta={"source": "sim", "seed": str(seed)},
    )
    return log, ia


def simulate(segments: list[Segment], seed: int = 0, cfg: ImuConfig | None = None) -> SimRecording:
    """Synthesise the sensor log and per-sample labels of a scenario.

    Parameters
    ----------
    segments : list of Segment
        The scenario, in time order.
    seed : int
        Seed of the person, the phone and all noise.
    cfg : ImuConfig, optional
        Sensor and pedestrian parameters.

    Returns
    -------
    SimRecording
        The log (time from 0 s) with per-sample labels.

    Examples
    --------
    >>> walk = [Segment("Standing,Straight,Flat", 3.0), Segment("Walking,Straight,Flat", 8.0),
    ...         Segment("Standing,Straight,Flat", 3.0)]
    >>> rec = simulate(walk, seed=0)
    >>> round(rec.log.duration), round(rec.log.acc.rate_hz), round(rec.log.gyro.rate_hz)
    (14, 100, 200)
    """
    cfg = cfg or ImuConfig()
    rng = np.random.default_rng(seed)
    fs = cfg.base_hz
    durs = np.array([s.duration for s in segments])
    bounds = np.concatenate([[0.0], np.cumsum(durs)])
    n = int(bounds[-1] * fs)
    t = np.arange(n) / fs
    seg_id = np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(segments) - 1)
    body = _Body.zeros(n)
    step_hz = rng.uniform(*cfg.step_hz)
    walk_amp = rng.uniform(*cfg.walk_amp)
    pitch_sit = np.deg2rad(rng.uniform(20, 35))
    for k, seg in enumerate(segments):
        a, b = round(bounds[k] * fs), round(bounds[k + 1] * fs)
        b = min(b, n)
        if b <= a:
            continue
        tt = t[a:b] - t[a]
        T = max(tt[-1], 1e-3) if len(tt) > 1 else 1e-3
        span = _Span(a, b, Motion.parse(seg.label), seg, tt, T, tt / T)
        _gait(body, span, rng, fs, step_hz, walk_amp)
        _turn(body, span)
        _vertical(body, span, cfg, fs)
        _posture(body, span, pitch_sit)
        _auxiliary(body, span)
    heading, R = _orientation(body, rng, cfg, t, step_hz, pitch_sit)
    signals = _device_signals(body, heading, R, rng, cfg)
    log, ia = _sensor_log(t, signals, body.z, rng, cfg, seed)
    labels = np.array([segments[i].label for i in seg_id[ia]], dtype=object)
    segs = tuple((float(bounds[k]), float(bounds[k + 1]), s.label) for k, s in enumerate(segments))
    return SimRecording(log, t[ia], labels, segs)


def simulate_many(
    n: int, seed: int = 0, duration_s: float = 180.0, cfg: ImuConfig | None = None
) -> list[SimRecording]:
    """``n`` independent random walks (each its own person, phone and building).

    Parameters
    ----------
    n : int
        Number of recordings.
    seed : int
        Seed; recording ``i`` depends only on ``(seed, i)``.
    duration_s : float
        Least duration of each scenario (s).
    cfg : ImuConfig, optional
        Sensor and pedestrian parameters.

    Returns
    -------
    list of SimRecording
        The recordings.

    Examples
    --------
    >>> recs = simulate_many(2, seed=0, duration_s=20.0)
    >>> len(recs), all(r.log.duration >= 20.0 for r in recs)
    (2, True)
    """
    out = []
    for i in range(n):
        rng = np.random.default_rng([seed, i])
        scen = random_scenario(rng, duration_s, (cfg or ImuConfig()).floor_h)
        out.append(simulate(scen, seed=int(rng.integers(2**31)), cfg=cfg))
    return out


# ---------------------------------------------------------------------------------------
# statistics vs the real sets


def _step_frequency(acc_mag: np.ndarray, rate: float, win_s: float = 5.0) -> np.ndarray:
    W = int(win_s * rate)
    if len(acc_mag) < W:
        return np.array([])
    segs = np.lib.stride_tricks.sliding_window_view(acc_mag, W)[:: W // 2]
    x = (segs - segs.mean(1, keepdims=True)) * np.hanning(W)
    n = 1 << int(np.ceil(np.log2(W * 4)))
    spec = np.abs(np.fft.rfft(x, n=n, axis=1))
    f = np.fft.rfftfreq(n, 1 / rate)
    band = (f > 1.2) & (f < 3.0)
    return f[band][np.argmax(spec[:, band], axis=1)]


def statistics(logs: list[SensorLog], labels: list[np.ndarray]) -> dict[str, float | None]:
    """Step frequency and acc std while walking; acc and gyro std at rest (median of 2-s windows).

    ``labels`` are per-acc-sample motion strings; walking = ``Walking,Straight,Flat``,
    rest = Standing/Sitting/Lying straight flat.

    Parameters
    ----------
    logs : list of SensorLog
        The recordings.
    labels : list of numpy.ndarray
        Per log, the label of each accelerometer sample.

    Returns
    -------
    dict of str to float or None
        ``step_hz``, ``walk_acc_std`` (m/s²), ``rest_acc_std`` (m/s²),
        ``rest_gyro_std_deg`` (deg/s), ``None`` without such windows, and the window counts
        ``n_walk_windows`` and ``n_rest_windows``.

    Examples
    --------
    >>> walk = [Segment("Standing,Straight,Flat", 3.0), Segment("Walking,Straight,Flat", 8.0),
    ...         Segment("Standing,Straight,Flat", 3.0)]
    >>> rec = simulate(walk, seed=0)
    >>> st = statistics([rec.log], [rec.sample_labels])
    >>> round(st["step_hz"], 1), round(st["rest_acc_std"], 2), st["n_rest_windows"]
    (1.9, 0.08, 2)
    """
    walk_f, walk_std, rest_acc, rest_gyro = [], [], [], []
    for log, lab in zip(logs, labels, strict=True):
        rate = log.acc.rate_hz
        mag = np.linalg.norm(log.acc.values, axis=1)
        lab = np.asarray(lab, dtype=object)
        walking = lab == "Walking,Straight,Flat"
        rest = np.isin(
            lab, ["Standing,Straight,Flat", "Sitting,Straight,Flat", "Lying,Straight,Flat"]
        )
        W = int(2 * rate)
        for mask, kind in ((walking, "walk"), (rest, "rest")):
            for a, b in _mask_runs(mask):
                if kind == "walk" and b - a >= 5 * rate:
                    walk_f.extend(_step_frequency(mag[a:b], rate).tolist())
                    walk_std.append(float(mag[a:b].std()))
                if kind == "rest" and b - a >= W:
                    segs = np.lib.stride_tricks.sliding_window_view(mag[a:b], W)[::W]
                    rest_acc.extend(segs.std(axis=1).tolist())
                    if log.gyro is not None:
                        gm = (log.gyro.t >= log.acc.t[a]) & (log.gyro.t < log.acc.t[b - 1])
                        g = log.gyro.values[gm]
                        Wg = max(2, int(2 * log.gyro.rate_hz))
                        if len(g) >= Wg:
                            gs = np.lib.stride_tricks.sliding_window_view(g, Wg, axis=0)[::Wg]
                            rest_gyro.extend(np.degrees(gs.std(axis=2).mean(axis=1)).tolist())

    def med(x: list[float]) -> float | None:
        return float(np.median(x)) if x else None

    return {
        "step_hz": med(walk_f),
        "walk_acc_std": med(walk_std),
        "rest_acc_std": med(rest_acc),
        "rest_gyro_std_deg": med(rest_gyro),
        "n_walk_windows": len(walk_f),
        "n_rest_windows": len(rest_acc),
    }


def _mask_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


__all__ = [
    "ImuConfig",
    "Segment",
    "SimRecording",
    "random_scenario",
    "simulate",
    "simulate_many",
    "statistics",
]
