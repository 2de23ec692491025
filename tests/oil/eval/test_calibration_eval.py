"""oil eval calibration on a small real subset: K binds per held-out phone fit its
calibration only; a phone made to read 12 dB weaker is recovered and localizes better."""

from __future__ import annotations

import json

import numpy as np
import pytest

from oil.datasets import uji_training

needs_uji = pytest.mark.data(uji_training())


@pytest.fixture(scope="module")
def weak_phones():
    """Building 0 of UJIIndoorLoc with the phone split's held-out phones 12 dB weaker."""
    from oil.eval.uji import load_uji, split, with_rssi

    d = load_uji(uji_training())
    b0 = d.subset(np.flatnonzero(d.building == 0))
    _, te = split(b0, "phone", seed=0)
    rssi = b0.rssi.copy()
    rssi[te] -= 12.0
    return with_rssi(b0, rssi), np.unique(b0.phone[te])


@needs_uji
def test_calibration_from_binds_recovers_a_weak_phone(weak_phones):
    from oil.eval.calibration import evaluate_calibration

    data, held = weak_phones
    doc = evaluate_calibration(
        data, ks=(0, 3), schemes=("offset",), method="hierarchical", max_test=150
    )
    none, cal = doc["results"]
    assert (none["k"], none["scheme"], cal["k"], cal["scheme"]) == (0, "none", 3, "offset")
    assert doc["phones"] == sorted(int(p) for p in held)
    assert none["n_test"] == cal["n_test"] == doc["n_test"] == 150  # same scans for every K
    assert none["calibrated_phones"] == 0 and none["transforms"] == {}
    fitted = [t for t in cal["transforms"].values() if t["calibrated"]]
    assert fitted and all(t["n_pairs"] >= doc["min_pairs"] for t in fitted)
    # Each weak phone is lifted by about the 12 dB it lost (plus its own offset).
    # measured: phone 13 (25 pairs) lifted by 16.9 dB (12 dB + its own offset); the mean
    # error falls 8.90 -> 4.63 m, the floor hit rises 0.88 -> 0.96
    assert [(t["alpha"], t["beta"]) for t in fitted] == [(pytest.approx(16.9, abs=1.5), 1.0)]
    assert none["mean_error_m"] == pytest.approx(8.90, abs=0.9)
    assert cal["mean_error_m"] == pytest.approx(4.63, abs=0.6)
    assert (none["floor_hit"], cal["floor_hit"]) == pytest.approx((0.88, 0.96), abs=0.03)


def _rows(rng):
    """1 building, 2 floors x 4 spaces, 4 users each with their own phone (phone 44 reads
    8 dB weaker), 5 scans per (space, user): 8 WAPs."""
    rows, t = [], 1_370_000_000
    for f in range(2):
        for s in range(4):
            base = np.array([-45 - 9 * abs(s - w % 4) - 14 * abs(f - w // 4) for w in range(8)])
            for user, phone in ((1, 11), (2, 22), (3, 33), (4, 44)):
                for _ in range(5):
                    r = np.rint(base + rng.normal(0, 2, 8) - (8 if phone == 44 else 0))
                    r = np.where(r < -100, 100, r).astype(int)
                    x, y = 10.0 * s + rng.normal(0, 0.5), 5.0 * f + rng.normal(0, 0.5)
                    rows.append([*r, round(x, 3), round(y, 3), f, 0, s + 1, 1, user, phone, t])
                    t += 7
    return rows


def test_cli_writes_json_and_png(tmp_path):
    from click.testing import CliRunner

    from cli.eval import calibration
    from tests.oil.eval.test_uji import _write

    csv = _write(tmp_path / "tiny.csv", _rows(np.random.default_rng(0)))
    out = tmp_path / "cal.json"
    args = ["--train", str(csv), "--k", "0", "--k", "2", "--scheme", "linear", "--min-pairs", "5"]
    args += ["--method", "hierarchical", "--json", str(out), "--png", str(tmp_path)]
    res = CliRunner().invoke(calibration, args)
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    assert [(r["k"], r["scheme"]) for r in doc["results"]] == [(0, "none"), (2, "linear")]
    assert doc["n_calibration_scans"] == 2 * 5 * len(doc["phones"])  # 2 binds of 5 scans each
    assert doc["results"][1]["calibrated_phones"] == len(doc["phones"])
    assert (tmp_path / "calibration_k_hierarchical.png").stat().st_size > 1000
    assert "floor" in res.output and "Traceback" not in res.output
    bad = CliRunner().invoke(calibration, ["--train", str(tmp_path / "nope.csv")])
    assert bad.exit_code == 2 and "does not exist" in bad.output  # a usage error
