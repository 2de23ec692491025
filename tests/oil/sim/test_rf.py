import numpy as np
import pytest
from shapely.geometry import box

from oil.floorplan.model import Building, Floor, Space, SpaceCategory
from oil.sim.rf import AccessPoint, BandParams, RFModel


def _floor(rooms):
    spaces = tuple(
        Space(
            f"r{i}", "OFF", SpaceCategory.ROOM, ((x0 + x1) / 2, (y0 + y1) / 2), box(x0, y0, x1, y1)
        )
        for i, (x0, y0, x1, y1) in enumerate(rooms)
    )
    return Building("t", (Floor("F1", 1, 0.0, spaces),))


BANDS = {"2.4": BandParams(-40.0, 2.0, 5.0, 15.0), "5": BandParams(-46.0, 2.4, 8.0, 20.0)}


def test_path_loss_monotone_in_distance_in_open_space():
    b = _floor([(0, 0, 100, 10)])
    rf = RFModel(b, [AccessPoint("a", (1.0, 5.0), 1)], BANDS, shadow_sigma=0.0)
    pts = np.c_[np.linspace(3, 99, 30), np.full(30, 5.0)]
    m = rf.mean_rssi(pts, 1)[:, 0]
    assert np.all(np.diff(m) < 0)
    # Eq. 2.1: -10 gamma log10(d) with gamma = 2 → 6 dB per doubling
    d = rf.mean_rssi(np.array([[11.0, 5.0], [21.0, 5.0]]), 1)[:, 0]
    assert d[0] - d[1] == pytest.approx(20 * np.log10(2), abs=1e-6)


def test_walls_counted_and_lose_power():
    rooms = [(0, 0, 10, 10), (10, 0, 20, 10), (20, 0, 30, 10)]
    b = _floor(rooms)
    ap = [AccessPoint("a", (2.0, 5.0), 1)]
    pts = np.array([[8.0, 5.0], [15.0, 5.0], [25.0, 5.0]])
    rf = RFModel(b, ap, BANDS, shadow_sigma=0.0)
    assert rf.walls_crossed(pts, 1)[:, 0].tolist() == [0, 1, 2]
    no_walls = {k: BandParams(v.p0, v.gamma, 0.0, v.floor_loss) for k, v in BANDS.items()}
    rf0 = RFModel(b, ap, no_walls, shadow_sigma=0.0)
    diff = rf0.mean_rssi(pts, 1)[:, 0] - rf.mean_rssi(pts, 1)[:, 0]
    np.testing.assert_allclose(diff, [0.0, 5.0, 10.0])


def test_five_ghz_weaker_than_two_four():
    b = _floor([(0, 0, 40, 10)])
    aps = [AccessPoint("a24", (1.0, 5.0), 1, "2.4"), AccessPoint("a5", (1.0, 5.0), 1, "5")]
    m = RFModel(b, aps, BANDS, shadow_sigma=0.0).mean_rssi(np.array([[20.0, 5.0]]), 1)
    assert m[0, 1] < m[0, 0]


def test_shadowing_correlation_decays_with_distance():
    b = _floor([(0, 0, 120, 120)])
    aps = [AccessPoint(f"a{i}", (60.0, 60.0), 1) for i in range(20)]
    rf = RFModel(b, aps, BANDS, shadow_sigma=4.0, shadow_corr=4.0, seed=1)
    f = rf.shadow[:, 0]
    assert f.std() == pytest.approx(4.0, rel=0.05)

    def corr(lag):
        a, c = f[:, :-lag, :].ravel(), f[:, lag:, :].ravel()
        return np.corrcoef(a, c)[0, 1]

    c1, c5, c20 = corr(1), corr(5), corr(20)
    assert c1 > c5 > c20
    assert c1 > 0.9 and abs(c20) < 0.15


def test_scans_add_fading():
    b = _floor([(0, 0, 40, 10)])
    rf = RFModel(b, [AccessPoint("a", (1.0, 5.0), 1)], BANDS, shadow_sigma=0.0, fading_sigma=2.0)
    pts = np.repeat([[20.0, 5.0]], 2000, 0)
    s = rf.scans(pts, 1, np.random.default_rng(0))[:, 0]
    assert s.std() == pytest.approx(2.0, rel=0.1)
    assert s.mean() == pytest.approx(rf.mean_rssi(pts[:1], 1)[0, 0], abs=0.2)
