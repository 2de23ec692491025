import numpy as np
import pytest

from oil.motion.preprocess import (
    PreprocessConfig,
    azimuth,
    gravity_direction,
    hard_iron_offset,
    lowpass,
    preprocess,
    tilt_angle,
    yaw_rate,
)
from oil.motion.sensor_log import SensorLog, Stream


def test_butterworth_passes_low_and_stops_high():
    rate = 100.0
    t = np.arange(0, 20, 1 / rate)
    low = np.sin(2 * np.pi * 0.5 * t)
    high = np.sin(2 * np.pi * 15 * t)
    for zp in (False, True):
        # 15 Hz is 2.3 octaves above 3 Hz: a 3rd-order filter attenuates it > 40 dB
        assert np.std(lowpass(high, rate, 3.0, 3, zero_phase=zp)[500:-500]) < 0.01
    y = lowpass(low + high, rate, 3.0, 3, zero_phase=True)[500:-500]
    assert np.std(y - low[500:-500]) < 0.01  # zero phase: the slow signal is untouched
    # -3 dB (half power) at the cut-off for the causal filter
    c = np.sin(2 * np.pi * 3.0 * t)
    g = np.std(lowpass(c, rate, 3.0)[500:-500]) / np.std(c[500:-500])
    assert g**2 == pytest.approx(0.5, abs=0.03)


def test_tilt_from_filtered_acceleration():
    rate = 100.0
    n = 3000
    tilt = np.deg2rad(30)
    up = np.array([0.0, np.sin(tilt), np.cos(tilt)])
    rng = np.random.default_rng(1)
    acc = 9.81 * up + rng.normal(0, 0.5, (n, 3))
    u = gravity_direction(acc, rate, PreprocessConfig())
    assert np.degrees(tilt_angle(u)[1000:]).mean() == pytest.approx(30, abs=1.0)


def test_yaw_rate_about_gravity():
    up = np.tile([0.0, 0.6, 0.8], (10, 1))
    w = 0.5 * up + np.array([0.8, 0.0, 0.0]) * 0.3  # x-axis is horizontal here
    np.testing.assert_allclose(yaw_rate(w, up), 0.5)


def test_hard_iron_offset_recovered():
    rng = np.random.default_rng(2)
    v = rng.normal(size=(400, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    offset = np.array([12.0, -30.0, 5.0])
    m = 45.0 * v + offset + rng.normal(0, 0.5, (400, 3))
    b, r = hard_iron_offset(m)
    np.testing.assert_allclose(b, offset, atol=0.5)
    assert r == pytest.approx(45.0, abs=0.5)


def test_hard_iron_degenerate_falls_back():
    m = np.tile([10.0, 20.0, 30.0], (50, 1))
    b, _ = hard_iron_offset(m)
    np.testing.assert_array_equal(b, 0)


def test_azimuth_follows_rotation_after_compensation():
    # a flat phone (z up) turning 90 degrees left; field north-down; hard-iron offset
    n = 200
    ang = np.linspace(0, np.pi / 2, n)
    north = np.array([0.0, 20.0, -40.0])
    offset = np.array([15.0, -8.0, 3.0])
    # world -> device for yaw psi: rotate vectors by -psi about z
    c, s = np.cos(ang), np.sin(ang)
    mdev = (
        np.stack(
            [c * north[0] + s * north[1], -s * north[0] + c * north[1], np.full(n, north[2])], 1
        )
        + offset
    )
    up = np.tile([0.0, 0.0, 1.0], (n, 1))
    az = azimuth(mdev, up, offset)
    assert np.degrees(az[-1] - az[0]) == pytest.approx(90.0, abs=0.5)
    # without compensation the change is wrong
    assert abs(np.degrees(azimuth(mdev, up)[-1] - azimuth(mdev, up)[0]) - 90) > 5


def test_preprocess_missing_sensors():
    t = np.arange(0, 5, 0.01)
    log = SensorLog(Stream(t, np.tile([0, 0, 9.81], (len(t), 1))))
    p = preprocess(log)
    assert p.yaw is None and p.azimuth is None and p.pressure is None
    assert p.acc_mag.shape == t.shape
