import numpy as np
import pytest

from oil.motion.sensor_log import SensorLog, SensorLogError, Stream, read_csv, write_csv


def _acc(n=50, rate=50.0):
    t = np.arange(n) / rate
    return Stream(t, np.tile([0.0, 0.0, 9.81], (n, 1)))


def test_valid_log_properties():
    log = SensorLog(_acc(), pressure=Stream(np.array([0.0, 0.5]), np.array([1013.0, 1013.1])))
    assert log.present == ("acc", "pressure")
    assert log.pressure.values.shape == (2, 1)
    assert log.acc.rate_hz == pytest.approx(50.0)
    assert log.duration == pytest.approx(49 / 50)


def test_non_monotonic_time_is_named():
    t = np.array([0.0, 0.1, 0.05, 0.2])
    with pytest.raises(
        SensorLogError, match=r"gyro: timestamps not strictly increasing at index 2"
    ):
        SensorLog(_acc(), gyro=Stream(t, np.zeros((4, 3))))


def test_nan_value_is_named():
    a = _acc()
    v = a.values.copy()
    v[7, 1] = np.nan
    with pytest.raises(SensorLogError, match=r"acc: value at index 7 .* NaN"):
        SensorLog(Stream(a.t, v))


def test_missing_accelerometer_and_bad_shapes():
    with pytest.raises(SensorLogError, match="accelerometer stream is required"):
        SensorLog(None)  # type: ignore[arg-type]
    with pytest.raises(SensorLogError, match="mag: expected 3 value columns"):
        SensorLog(_acc(), mag=Stream(np.arange(3.0), np.zeros((3, 2))))
    with pytest.raises(SensorLogError, match="empty"):
        SensorLog(_acc(), gyro=Stream(np.array([]), np.zeros((0, 3))))


def test_without_and_slice():
    log = SensorLog(_acc(), gyro=Stream(_acc().t, np.zeros((50, 3))))
    assert log.without("gyro").gyro is None
    s = log.slice(0.2, 0.4)
    assert s.acc.t.min() >= 0.2 and s.acc.t.max() < 0.4


def test_csv_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.005, 0.015, 40))
    log = SensorLog(
        Stream(t, rng.normal(size=(40, 3))),
        gyro=Stream(t[::2], rng.normal(size=(20, 3))),
        pressure=Stream(t[::10], 1000 + rng.normal(size=(4, 1))),
        extras={"rotvec": Stream(t[::4], rng.normal(size=(10, 4)))},
        meta={"device": "test"},
    )
    p = tmp_path / "log.csv"
    write_csv(log, p)
    back = read_csv(p)
    assert back.meta == {"device": "test"}
    assert back.mag is None
    np.testing.assert_allclose(back.acc.values, log.acc.values, rtol=1e-6)
    np.testing.assert_allclose(back.gyro.t, log.gyro.t, atol=1e-6)
    np.testing.assert_allclose(back.pressure.values, log.pressure.values, rtol=1e-6)
    assert back.extras["rotvec"].values.shape == (10, 4)


def test_csv_errors(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("t,x\n1,2\n")
    with pytest.raises(SensorLogError, match="not an OIL sensor log"):
        read_csv(p)
    p.write_text("# oil-sensor-log v1\nt_s,sensor,v0,v1,v2\n0.0,gyro,1,2,3\n")
    with pytest.raises(SensorLogError, match="no 'acc' rows"):
        read_csv(p)
    p.write_text("# oil-sensor-log v1\nt_s,sensor,v0,v1,v2\n0.1,acc,1,2,3\n0.0,acc,1,2,3\n")
    with pytest.raises(SensorLogError, match="not strictly increasing"):
        read_csv(p)
