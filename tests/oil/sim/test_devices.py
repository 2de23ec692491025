import numpy as np

from oil.sim.devices import THESIS_DEVICES, DeviceModel, aps_per_scan


def test_offset_scale_threshold_and_ceiling():
    d = DeviceModel(
        "x", offset=5.0, scale=1.0, dispersion=0.0, threshold=-90.0, ceiling=-30.0, miss_rate=0.0
    )
    r = np.array([[-70.0, -96.0, -20.0, -86.0]])
    out = d.observe(r, np.array(["2.4"] * 4), np.random.default_rng(0))
    assert out[0, 0] == -65.0
    assert np.isnan(out[0, 1])  # -96 + 5 = -91 < threshold -90: not detected
    assert out[0, 2] == -30.0  # clipped at the ceiling
    assert out[0, 3] == -81.0


def test_scale_pivots_and_bands_and_missed_scans():
    d = DeviceModel(
        "x", offset=0.0, scale=2.0, dispersion=0.0, threshold=-120.0, miss_rate=0.0, bands=("2.4",)
    )
    out = d.observe(np.array([[-60.0, -60.0]]), np.array(["2.4", "5"]), np.random.default_rng(0))
    assert out[0, 0] == -50.0 and np.isnan(out[0, 1])
    dead = DeviceModel("y", scan_miss=1.0)
    assert np.isnan(
        dead.observe(np.full((3, 2), -50.0), np.array(["2.4"] * 2), np.random.default_rng(0))
    ).all()


def test_laptops_see_about_twice_the_aps_of_phones():
    rng = np.random.default_rng(0)
    true = rng.uniform(-100, -40, (500, 60))
    bands = np.array(["2.4", "5"] * 30)
    laptop = aps_per_scan(THESIS_DEVICES["D901C"].observe(true, bands, rng))
    phone = aps_per_scan(THESIS_DEVICES["N95"].observe(true, bands, rng))
    assert laptop > 1.8 * phone
