"""Motion labelling speed: features + CRF decoding, as a multiple of real time, one core.

    .venv/bin/python bench/bench_motion.py [--minutes 10]

Trains a small labeller on simulated logs, then times feature extraction and Viterbi
decoding on a fresh simulated log (100/200/20/2 Hz acc/gyro/mag/baro) and, if present,
on a HAPT recording (50 Hz acc+gyro). Prints seconds and the real-time factor.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import time

import numpy as np

from oil.datasets import hapt_file
from oil.motion.features import extract, labels_at
from oil.motion.labeller import MotionLabeller
from oil.sim.imu import simulate_many


def _time(fn, repeat: int = 3):
    best, out = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def bench(name: str, model: MotionLabeller, log) -> None:
    tf, table = _time(lambda: model.features(log))
    td, _ = _time(lambda: model.predict_table(table))
    dur = log.duration
    print(
        f"{name:28s} {dur / 60:6.1f} min  features {tf:6.3f} s  decoding {td:6.3f} s  "
        f"total {tf + td:6.3f} s  -> {dur / (tf + td):7.0f}x real time "
        f"({table.n_frames} frames, {len(table.names)} feature columns)"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    a = ap.parse_args()
    train = simulate_many(6, seed=11, duration_s=120)
    tabs = [extract(r.log) for r in train]
    labs = [
        labels_at(r.sample_t, r.sample_labels, t.frame_t) for r, t in zip(train, tabs, strict=True)
    ]
    model = MotionLabeller(max_iterations=60).fit([r.log for r in train], labs, tabs)
    test = simulate_many(1, seed=12, duration_s=a.minutes * 60)[0]
    bench("simulated (acc+gyro+mag+baro)", model, test.log)
    bench("simulated, acc+gyro only", model, test.log.without("mag", "pressure"))
    if hapt_file().exists():
        from oil.motion.readers import read_hapt

        rec = max(read_hapt(hapt_file(), {1, 2}), key=lambda r: r.log.duration)
        bench("HAPT recording (50 Hz)", model, rec.log)


if __name__ == "__main__":
    main()
