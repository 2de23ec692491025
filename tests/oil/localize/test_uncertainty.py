"""The uncertainty radius: quantile regression, the models, their use by the localizers."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oil.fingerprint import FingerprintDB
from oil.localize import HierarchicalLocalizer, HybridLocalizer, ReferenceScans
from oil.localize.naive_bayes import Localization
from oil.localize.uncertainty import (
    DEFAULT_RADIUS_MODELS,
    FINGERPRINT_FEATURES,
    HYBRID_FEATURES,
    RadiusModel,
    feature_value,
    fit_radius_model,
    quantile_regression,
)


def _res(spread=1.0, evidence=1.0, floor_probability=0.9, **kw):
    return Localization(
        (), np.zeros(0), None, (), (0.0, 0.0), False, None, evidence, 5,
        floor_probability=floor_probability, spread=spread, **kw,
    )  # fmt: skip


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0.5, 0.68, 0.95]))
def test_quantile_regression_holds_its_level_in_sample(seed, level):
    # y = 1 + 2 x + noise growing with x: the fitted line has ~level of the points below it
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 3, 300)
    y = 1 + 2 * x + rng.exponential(0.5 + x)
    b = quantile_regression(np.c_[np.ones_like(x), x], y, level)
    below = np.mean(y <= b[0] + b[1] * x + 1e-9)
    assert abs(below - level) <= 0.02 + 2 / 300


def test_quantile_regression_recovers_a_known_quantile():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 1, 4000)
    y = 3 * x + rng.normal(0, 1, 4000)  # 0.95 quantile: 3 x + 1.645
    b = quantile_regression(np.c_[np.ones_like(x), x], y, 0.95)
    assert b == pytest.approx([1.645, 3.0], abs=0.15)


def test_fitted_model_covers_its_levels_and_grows_with_spread():
    rng = np.random.default_rng(1)
    spreads = rng.uniform(0, 20, 600)
    errors = rng.exponential(1 + spreads / 2)
    res = [_res(spread=s) for s in spreads]
    m = fit_radius_model(res, errors, features=("spread",))
    for level in (0.68, 0.95):
        r = np.array([m.radius(x, level) for x in res])
        assert abs(np.mean(errors <= r) - level) < 0.02
    assert m.radius(_res(spread=20.0)) > m.radius(_res(spread=0.0))
    assert m.radius(_res(), 0.95) > m.radius(_res(), 0.68)
    assert RadiusModel.from_dict(m.to_dict()) == m
    with pytest.raises(KeyError):
        m.radius(_res(), 0.5)


def test_results_without_a_position_are_skipped():
    res = [_res(spread=s) for s in np.linspace(0, 5, 40)]
    res.append(Localization((), np.zeros(0), None, (), None, True, "x", -np.inf, 0))
    m = fit_radius_model(res, np.r_[np.linspace(1, 5, 40), np.nan], levels=(0.5,))
    assert m.features == FINGERPRINT_FEATURES  # no k-NN similarity in the results


def test_feature_values_are_bounded_and_unknown_names_raise():
    r = _res(spread=0.0, evidence=-50.0, floor_probability=None)
    assert feature_value(r, "evidence") == -3.0
    assert feature_value(r, "floor_doubt") == 0.0
    assert feature_value(r, "disagreement") == 0.0
    assert feature_value(_res(evidence=-math.inf), "evidence") == -3.0
    with pytest.raises(ValueError, match="unknown radius feature"):
        feature_value(r, "colour")


def _db():
    db = FingerprintDB()
    rng = np.random.default_rng(0)
    for i, (x, f) in enumerate([(0.0, "1"), (10.0, "1"), (20.0, "1"), (0.0, "2")]):
        scans = [{"a": -50 - 10 * i + rng.normal(0, 2), "b": -80 + 10 * i} for _ in range(8)]
        db.add_scans(f"s{i}", scans)
        db.set_space_info(f"s{i}", position=(x, 0.0), building="B", floor=f)
    return db


def test_localizers_attach_the_default_model_of_their_kind_or_a_given_one():
    db = _db()
    res = HierarchicalLocalizer(min_evidence=-np.inf).fit(db).localize({"a": -61, "b": -70})
    assert res.similarity is None and res.disagreement is None
    fp = DEFAULT_RADIUS_MODELS["fingerprints"]
    assert res.radius(0.68) == pytest.approx(fp.radius(res, 0.68))
    assert 0 < res.radius(0.68) < res.radius(0.95)
    scans = ReferenceScans(
        np.array([[-50.0, -80.0], [-60.0, -70.0], [-70.0, -60.0]]),
        ("a", "b"),
        np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]]),
        ("s0", "s1", "s2"),
    )
    hyb = HybridLocalizer(min_evidence=-np.inf).fit(db, scans).localize({"a": -61, "b": -70})
    assert hyb.similarity == pytest.approx(1.0, abs=0.01)  # the second reference scan
    assert hyb.disagreement is not None and hyb.disagreement >= 0
    assert DEFAULT_RADIUS_MODELS["hybrid"].features == HYBRID_FEATURES
    assert hyb.radius() == pytest.approx(DEFAULT_RADIUS_MODELS["hybrid"].radius(hyb, 0.68))
    const = RadiusModel((), {0.68: (math.log(8.0),)})
    mine = HierarchicalLocalizer(min_evidence=-np.inf, radius_model=const).fit(db)
    assert mine.localize({"a": -61, "b": -70}).radius(0.68) == pytest.approx(7.0)
