"""Benchmark: computing a building's device-calibration document (server/services/
calibration.py) for a large building, without a database: the two queries are answered
from memory (features as JSON text, decoded as a driver would). Prints figures; no asserts.

    .venv/bin/python bench/bench_calibration.py [--binds 20000] [--spaces 1000] [--aps 500]

"cold": every bind's features decoded (a fresh server process); "warm": per-bind
contributions memoised (what a later request after a few new binds costs).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import sys
import time
import uuid
from pathlib import Path
from types import SimpleNamespace

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

import server.services.calibration as svc


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--binds", type=int, default=20000)
    ap.add_argument("--spaces", type=int, default=1000)
    ap.add_argument("--aps", type=int, default=500)
    ap.add_argument("--per-bind", type=int, default=30, help="APs heard per bind")
    ap.add_argument("--models", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    rng = np.random.default_rng(0)
    binds, feats = [], {}
    for i in range(a.binds):
        heard = rng.choice(a.aps, a.per_bind, replace=False)
        mean = {
            f"aa:bb:cc:dd:{h // 256:02x}:{h % 256:02x}": round(float(v), 3)
            for h, v in zip(heard, rng.uniform(-95, -40, a.per_bind), strict=True)
        }
        counts = {b: [40, 1, 2, 0, 1] for b in mean}
        row = SimpleNamespace(
            id=i,
            client_uuid=uuid.uuid4(),
            space_id=int(rng.integers(a.spaces)),
            model=f"model-{int(rng.integers(a.models))}",
        )
        binds.append(row)
        feats[i] = (json.dumps(mean), json.dumps(counts))

    class Session:
        def execute(self, stmt, params):
            if stmt is svc._Q_ACCEPTED:
                return SimpleNamespace(all=lambda: binds)
            got = [(i, json.loads(feats[i][0]), json.loads(feats[i][1])) for i in params["ids"]]
            return SimpleNamespace(all=lambda: got)

    b = SimpleNamespace(id=1, name="bench")
    print(
        f"{a.binds} binds x {a.per_bind} APs, {a.spaces} spaces, {a.aps} APs, "
        f"{a.models} models; load {os.getloadavg()[0]:.1f}"
    )
    for r in range(a.repeat):
        svc._CONTRIB.clear()
        t = time.perf_counter()
        doc = svc.compute_calibration(Session(), building=b, version=1)
        cold = time.perf_counter() - t
        t = time.perf_counter()
        svc.compute_calibration(Session(), building=b, version=2)
        warm = time.perf_counter() - t
        n_cal = sum(m["calibrated"] for m in doc["models"].values())
        print(f"run {r + 1}: cold {cold:.2f} s, warm {warm:.2f} s ({n_cal} models calibrated)")


if __name__ == "__main__":
    main()
