"""Small simulated data set and a tiny trained labeller, shared by the motion tests."""

from __future__ import annotations

import numpy as np
import pytest

from oil.motion.features import FeatureConfig, extract, labels_at
from oil.motion.labeller import MotionLabeller
from oil.sim.imu import simulate_many


@pytest.fixture(scope="session")
def sim_data():
    recs = simulate_many(6, seed=7, duration_s=100.0)
    cfg = FeatureConfig()
    tables = [extract(r.log, cfg) for r in recs]
    labels = [
        labels_at(r.sample_t, r.sample_labels, t.frame_t) for r, t in zip(recs, tables, strict=True)
    ]
    return recs, tables, labels


@pytest.fixture(scope="session")
def tiny_model(sim_data):
    recs, tables, labels = sim_data
    m = MotionLabeller(max_iterations=40)
    return m.fit([r.log for r in recs[:4]], labels[:4], tables[:4])


def frame_accuracy(true: np.ndarray, pred: np.ndarray) -> float:
    m = true != ""
    return float((true[m] == pred[m]).mean())
