"""Cross-device evaluation (Figs. 4-2, 4-4, 4-7, 4-8) on a synthetic two-phone data set."""

import numpy as np
import pytest

from oil.eval.devices import Device, colocated_pairs, plot, run_pairs, self_split
from oil.eval.uji import UJIData


def _data(rng) -> UJIData:
    """3 x 4 grid of spaces, 6 APs; phone 2 reads 8 dB lower and misses weak APs."""
    rows, meta = [], []
    t = 0
    ap_xy = rng.uniform(0, 30, (6, 2))
    for s in range(12):
        xy = np.array([10.0 * (s % 4), 10.0 * (s // 4)])
        mean = -35 - 20 * np.log10(1 + np.hypot(*(ap_xy - xy).T))
        for user, phone, off in ((1, 1, 0.0), (2, 2, -8.0)):
            for _ in range(8):
                r = np.rint(mean + off + rng.normal(0, 2, 6))
                if phone == 2:
                    r[r < -75] = np.nan
                rows.append(r)
                meta.append((xy[0], xy[1], 0, 0, s + 1, 1, user, phone, t))
                t += 1
    m = np.array(meta)
    return UJIData(
        np.array(rows),
        tuple(f"WAP{i:03d}" for i in range(1, 7)),
        m[:, 0],
        m[:, 1],
        *(m[:, j].astype(np.int64) for j in range(2, 9)),
    )


def test_pairs_and_self_split() -> None:
    d = _data(np.random.default_rng(0))
    pairs = colocated_pairs(d, min_spaces=5, min_test_scans=10)
    assert {(t.name, s.name) for t, s, _ in pairs} == {("u1/p1", "u2/p2"), ("u2/p2", "u1/p1")}
    early, late = self_split(d, Device(1, 1))
    assert len(early) == len(late) == 48
    assert not set(early) & set(late)


def test_run_and_plots(tmp_path) -> None:
    d = _data(np.random.default_rng(1))
    plan = colocated_pairs(d, min_spaces=5, min_test_scans=10)
    shared = plan[0][2]
    plan.append((Device(1, 1), Device(1, 1), shared))
    res = run_pairs(d, plan, kernel_widths=(0.0, 4.0), max_test=40)
    assert [p["group"] for p in res["pairs"]] == [
        "different_model",
        "different_model",
        "same_device",
    ]
    p = res["pairs"][0]
    assert set(p["kde"]) == {"0.0", "4.0"} and p["hist"] == p["kde"]["0.0"]
    assert p["linear"]["n_pairs"] > 0
    assert p["kl"] > 0
    summ = res["summary"]
    assert {"same_device", "different_model", "findings", "kl_error_correlation"} <= set(summ)
    # Eq. 4.4 undoes most of a pure 8 dB offset for the Gaussian estimator
    assert summ["different_model"]["gauss_linear"] <= summ["different_model"]["gauss"] + 1e-9
    # Eq. 4.4 fitted each way recovers the pure 8 dB offset at a typical -60 dB reading
    # (measured 8.12 and -7.74 dB; beta 1.02 and 0.90 from the weak phone's missing APs)
    for pair, offset in zip(res["pairs"][:2], (8.0, -8.0), strict=True):
        lin = pair["linear"]
        assert lin["alpha"] + (lin["beta"] - 1.0) * -60.0 == pytest.approx(offset, abs=0.5)
        assert lin["beta"] == pytest.approx(1.0, abs=0.12)
    paths = plot(res, tmp_path)
    assert len(paths) == 4 and all(q.stat().st_size > 1000 for q in paths)


def test_cli_quick(tmp_path) -> None:
    import json

    from click.testing import CliRunner

    from cli.eval import devices

    d = _data(np.random.default_rng(2))
    head = (
        ",".join(d.ap_ids)
        + ",LONGITUDE,LATITUDE,FLOOR,BUILDINGID,SPACEID,RELATIVEPOSITION,USERID,PHONEID,TIMESTAMP"
    )
    rows = [
        ",".join(
            ["100" if np.isnan(v) else str(int(v)) for v in d.rssi[i]]
            + [str(d.x[i]), str(d.y[i])]
            + [
                str(int(getattr(d, f)[i]))
                for f in ("floor", "building", "space", "relpos", "user", "phone", "timestamp")
            ]
        )
        for i in range(len(d))
    ]
    path = tmp_path / "phones.csv"
    path.write_text(head + "\n" + "\n".join(rows) + "\n")
    out = tmp_path / "out"
    # the default pair filter needs >= 10 shared spaces and >= 50 test scans: 12 spaces x 8 scans
    r = CliRunner().invoke(
        devices,
        ["--train", str(path), "--quick", "--out", str(out), "--json", str(tmp_path / "d.json")],
    )
    assert r.exit_code == 0, r.output
    doc = json.loads((tmp_path / "d.json").read_text())
    assert doc["kernel_widths"] == [0.0, 4.0, 8.0]
    # seeded: 2 pairs of each kind; the widest kernel wins, detection features do not hurt
    s = doc["summary"]
    assert s["findings"] == {
        "best_kernel_width_db": 8.0,
        "wide_kernel_beats_hist_and_gauss": True,
        "linear_transform_helps_gauss": True,
        "detection_features_hurt": False,
    }
    assert s["different_model"]["n_pairs"] == s["same_device"]["n_pairs"] == 2
    assert s["different_model"]["kde"] == pytest.approx(
        {"0.0": 20.69, "4.0": 17.09, "8.0": 13.04}, abs=1.0
    )
    assert len(list(out.glob("fig4_*.png"))) == 4
