"""``oil eval uji``'s two calibration designs: the service's (fingerprints) and one phone's
scale (reference)."""

import numpy as np
import pytest

from oil.eval.uji import (
    CALIBRATION_SCALES,
    DEFAULT_CALIBRATION_SCALE,
    UjiEvalConfig,
    calibrate_devices,
    calibrate_to_fingerprints,
    evaluate,
    load_uji,
)
from tests.oil.eval.test_uji import _synthetic_rows, _write


def _data(tmp_path, seed=0):
    return load_uji(_write(tmp_path / "t.csv", _synthetic_rows(np.random.default_rng(seed))))


def test_fingerprint_scale_maps_test_scans_onto_the_raw_pool(tmp_path):
    d = _data(tmp_path)  # phone 22 reads 5 dB below phone 11 in every space
    train, test, cal = calibrate_to_fingerprints(d, d)
    assert train is d  # the fingerprints and reference scans stay raw, as on the server
    a = {m: t["alpha"] for m, t in cal["transforms"].items()}
    assert cal["reference"] == "fingerprints" and cal["uncalibrated"] == []
    # both phones in every space equally: each lands on their mean, 2.5 dB from itself
    assert a["11"] == pytest.approx(-2.5, abs=0.5) and a["22"] == pytest.approx(2.5, abs=0.5)
    assert a["11"] + a["22"] == pytest.approx(0.0, abs=0.2)
    m = d.phone == 22
    shift = test.rssi[m] - d.rssi[m]
    assert np.allclose(shift[np.isfinite(shift)], a["22"])
    # the reference design instead moves training and test onto phone 11's or 22's scale
    rtrain, _, rcal = calibrate_devices(d, d)
    assert rcal["reference"] in ("11", "22") and not np.array_equal(rtrain.rssi, d.rssi, True)


def test_a_phone_unseen_in_training_keeps_its_readings(tmp_path):
    d = _data(tmp_path)
    train, test = d.subset(np.flatnonzero(d.phone == 11)), d.subset(np.flatnonzero(d.phone == 22))
    _, out, cal = calibrate_to_fingerprints(train, test)
    assert np.array_equal(out.rssi, test.rssi, equal_nan=True)
    # alone in the pool a phone is its own scale: no pairs with other phones, identity
    assert cal["uncalibrated"] == ["11"] and cal["transforms"] == {}


def test_evaluate_uses_the_chosen_design(tmp_path):
    d = _data(tmp_path, 1)
    train, test = d.subset(np.arange(0, len(d), 2)), d.subset(np.arange(1, len(d), 2))
    assert DEFAULT_CALIBRATION_SCALE == "fingerprints" and set(CALIBRATION_SCALES) == {
        "fingerprints",
        "reference",
    }
    fp = evaluate(train, test, method="hierarchical")
    ref = evaluate(train, test, method="hierarchical", calibration_scale="reference")
    assert fp["device_calibration"]["reference"] == "fingerprints"
    assert ref["device_calibration"]["reference"] in ("11", "22")
    assert "device_calibration" not in evaluate(train, test, method="hierarchical", calibrate=False)
    with pytest.raises(ValueError, match="calibration scale"):
        evaluate(train, test, method="hierarchical", calibration_scale="phone")
    with pytest.raises(ValueError, match="calibration scale"):
        UjiEvalConfig(calibration_scale="phone")


def test_cli_option(tmp_path):
    from click.testing import CliRunner

    from cli.main import cli

    path = _write(tmp_path / "t.csv", _synthetic_rows(np.random.default_rng(2)))
    out = tmp_path / "o.json"
    args = ["eval", "uji", "--train", str(path), "--split", "phone", "--radius-folds", "0"]
    r = CliRunner().invoke(cli, [*args, "--method", "hierarchical", "--json", str(out)])
    assert r.exit_code == 0, r.output
    import json

    assert json.loads(out.read_text())["calibration_scale"] == "fingerprints"
    r = CliRunner().invoke(cli, [*args, "--calibration-scale", "reference", "--json", str(out)])
    assert r.exit_code == 0, r.output
    assert json.loads(out.read_text())["calibration_scale"] == "reference"
