import numpy as np
import pytest

from oil.motion.labels import Motion
from oil.sim.imu import ImuConfig, Segment, random_scenario, simulate, simulate_many, statistics

W = "Walking,Straight,Flat"
S = "Standing,Straight,Flat"


def test_pressure_change_per_floor_in_lift_and_stairs():
    cfg = ImuConfig()
    segs = [
        Segment(S, 5),
        Segment("Standing,Straight,ElevatorUp", 2 * 3.5 / 1.2 + 2, {"floors": 2, "speed": 1.2}),
        Segment(S, 5),
    ]
    rec = simulate(segs, seed=1)
    p = rec.log.pressure
    before = p.values[p.t < 4, 0].mean()
    after = p.values[p.t > rec.log.t1 - 4, 0].mean()
    assert (before - after) * 100 == pytest.approx(2 * cfg.pa_per_floor, abs=6)  # ~50 Pa/floor
    stairs = [
        Segment(W, 3),
        Segment("Walking,Straight,StairDown", 8, {"floors": 1.0}),
        Segment(W, 3),
    ]
    rec = simulate(stairs, seed=2)
    p = rec.log.pressure
    drop = p.values[p.t > rec.log.t1 - 2, 0].mean() - p.values[p.t < 2, 0].mean()
    assert drop * 100 == pytest.approx(cfg.pa_per_floor, abs=6)


def test_lift_has_acceleration_pulses():
    segs = [Segment(S, 4), Segment("Standing,Straight,ElevatorUp", 8, {"floors": 2}), Segment(S, 4)]
    rec = simulate(segs, seed=3)
    a = np.linalg.norm(rec.log.acc.values, axis=1)
    t = rec.log.acc.t
    k = np.ones(50) / 50
    sm = np.convolve(a, k, mode="same")
    rest = np.median(sm[t < 3])
    assert sm[(t > 4) & (t < 6)].max() - rest > 0.3  # start: pushed up
    assert rest - sm[(t > 10) & (t < 12)].min() > 0.3  # stop: lighter


def test_rates_noise_and_labels():
    cfg = ImuConfig()
    rec = simulate([Segment(S, 10)], seed=4)
    log = rec.log
    assert log.acc.rate_hz == pytest.approx(cfg.acc_hz, rel=0.01)
    assert log.gyro.rate_hz == pytest.approx(cfg.gyro_hz, rel=0.01)
    assert log.mag.rate_hz == pytest.approx(cfg.mag_hz, rel=0.01)
    assert log.pressure.rate_hz == pytest.approx(cfg.baro_hz, rel=0.01)
    assert np.linalg.norm(log.acc.values, axis=1).mean() == pytest.approx(9.81, abs=0.3)
    assert set(rec.sample_labels) == {S}


def test_turn_integrates_to_its_angle():
    segs = [Segment(W, 3), Segment("Walking,LeftTurn,Flat", 1.5, {"angle": 90}), Segment(W, 3)]
    rec = simulate(segs, seed=5, cfg=ImuConfig(gyro_bias_deg=0, gyro_drift_deg=0, wobble_deg=0))
    from oil.motion.preprocess import preprocess

    p = preprocess(rec.log)
    total = np.degrees(np.sum(p.yaw) / p.rate_hz)
    assert total == pytest.approx(90, abs=8)


def test_indoor_magnetic_disturbance_varies_the_field():
    scen = random_scenario(np.random.default_rng(0), 60)
    calm = simulate(scen, seed=6, cfg=ImuConfig(mag_disturbance=0.0, hard_iron=0.0))
    noisy = simulate(scen, seed=6, cfg=ImuConfig(mag_disturbance=10.0, hard_iron=0.0))
    mc = np.linalg.norm(calm.log.mag.values, axis=1)
    mn = np.linalg.norm(noisy.log.mag.values, axis=1)
    assert mc.mean() == pytest.approx(np.linalg.norm(ImuConfig().earth_field), rel=0.05)
    assert mn.std() > 2 * mc.std()


def test_scenarios_cover_vocabulary_and_are_seeded():
    recs = simulate_many(8, seed=1, duration_s=150)
    labs = set().union(*[set(r.sample_labels) for r in recs])
    for want in (
        "DoorOpen",
        "ButtonPress",
        "Walking,LeftTurn,Flat",
        "Walking,RightTurn,Flat",
        "Standing,Straight,ElevatorUp",
        "Standing,Straight,ElevatorDown",
        "Walking,Straight,StairUp",
        "Walking,Straight,StairDown",
        "SittingDown,Straight,Flat",
    ):
        assert want in labs, want
    assert all(Motion.parse(lab) for lab in labs)
    again = simulate_many(1, seed=1, duration_s=150)[0]
    np.testing.assert_array_equal(again.log.acc.values, recs[0].log.acc.values)


def test_statistics_in_realistic_ranges():
    recs = simulate_many(3, seed=1, duration_s=120)
    s = statistics([r.log for r in recs], [r.sample_labels for r in recs])
    assert 1.5 < s["step_hz"] < 2.3
    assert 1.0 < s["walk_acc_std"] < 4.0
    assert s["rest_acc_std"] < 0.2
