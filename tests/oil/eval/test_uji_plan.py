"""The floor plan and bind stream derived from a UJIIndoorLoc-format file."""

import numpy as np
from shapely.geometry import Point

from oil.eval.uji import load_uji
from oil.eval.uji_plan import bssid, uji_binds, uji_buildings
from tests.oil.eval.test_uji import _synthetic_rows, _write


def _data(tmp_path):
    return load_uji(_write(tmp_path / "t.csv", _synthetic_rows(np.random.default_rng(0))))


def test_plan_cells_around_reference_points(tmp_path):
    d = _data(tmp_path)
    plans = uji_buildings(d)
    assert [p.name for p in plans] == ["uji-b0", "uji-b1"]
    for p in plans:
        assert [f.name for f in p.floors] == ["0", "1"]
        names = [s.name for f in p.floors for s in f.spaces]
        assert len(names) == len(set(names)) == 6  # unique in the building
        for f in p.floors:
            cells = [s.polygon for s in f.spaces]
            for s in f.spaces:
                assert s.polygon.is_valid and s.polygon.contains(Point(s.centroid))
            for i in range(len(cells)):  # Voronoi cells do not overlap
                for j in range(i + 1, len(cells)):
                    assert cells[i].intersection(cells[j]).area < 1e-6
    # the centroid is the mean position of the space's scans (as build_db places it)
    b0 = plans[0].floor("1").space("1-2-2")
    rows = (d.building == 0) & (d.floor == 1) & (d.space == 2)
    assert b0.centroid == (float(d.x[rows].mean()), float(d.y[rows].mean()))


def test_binds_in_time_order_one_per_visit(tmp_path):
    d = _data(tmp_path)
    binds = uji_binds(d)
    # 2 buildings x 2 floors x 3 spaces x 2 users, each a run of 6 scans 7 s apart
    assert len(binds) == 24 and all(len(b.rows) == 6 for b in binds)
    starts = [b.start(d) for b in binds]
    assert starts == sorted(starts)
    b = binds[0]
    assert {int(x) for x in d.user[b.rows]} == {b.user} and b.space == "0-1-2"
    split = uji_binds(d, max_seconds=20)  # 35 s a run: cut in two intervals of <= 20 s
    assert len(split) == 48
    assert all(np.ptp(d.timestamp[s.rows]) <= 20 for s in split)


def test_bssid():
    assert bssid("WAP001") == "02:00:00:00:00:01"
    assert bssid("WAP520") == "02:00:00:00:02:08"
