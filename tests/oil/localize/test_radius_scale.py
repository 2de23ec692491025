"""A device's own radius scale, learned from its binds."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from oil.localize.radius_scale import DeviceRadiusScale


def test_no_bind_no_shift() -> None:
    sc = DeviceRadiusScale()
    assert sc.n_binds == 0 and sc.shift(0.68) == 0.0 and sc.shift(0.95) == 0.0
    assert sc.apply(7.5, 0.68) == pytest.approx(7.5) and sc.apply(None) is None


def test_the_shift_is_the_shrunk_68_quantile_of_the_log_residuals() -> None:
    rng = np.random.default_rng(0)
    err = rng.uniform(1, 30, 12)
    r68 = rng.uniform(2, 10, 12)
    sc = DeviceRadiusScale(prior_binds=4.0)
    for e, r in zip(err, r68, strict=True):
        sc.observe(float(e), {0.68: float(r), 0.95: float(3 * r)})
    s = np.log1p(err) - np.log1p(r68)
    want = 12 / 16 * np.quantile(s, 0.68)
    assert sc.shift(0.68) == pytest.approx(want) and sc.shift(0.95) == pytest.approx(want)
    assert sc.apply(5.0, 0.95) == pytest.approx(math.expm1(math.log1p(5.0) + want))
    per = DeviceRadiusScale(prior_binds=4.0, per_level=True, residuals=sc.residuals)
    s95 = np.log1p(err) - np.log1p(3 * r68)
    assert per.shift(0.95) == pytest.approx(12 / 16 * np.quantile(s95, 0.95))


def test_a_device_with_larger_errors_gets_larger_radii_and_back() -> None:
    sc = DeviceRadiusScale(prior_binds=0.0, window=5)
    for _ in range(5):
        sc.observe(20.0, {0.68: 5.0})
    assert sc.apply(5.0) == pytest.approx(20.0)
    for _ in range(5):  # the window forgets the old binds
        sc.observe(2.0, {0.68: 5.0})
    assert sc.n_binds == 5 and sc.apply(5.0) == pytest.approx(2.0)


def test_bad_observations_are_skipped_and_the_state_round_trips() -> None:
    sc = DeviceRadiusScale()
    sc.observe(float("nan"), {0.68: 3.0})
    sc.observe(4.0, {0.68: None, 0.95: float("nan")})
    assert sc.n_binds == 0
    sc.observe(4.0, {0.68: 3.0, 0.95: 9.0})
    back = DeviceRadiusScale.from_dict(json.loads(json.dumps(sc.to_dict())))
    assert back == sc and back.shifts() == sc.shifts()
