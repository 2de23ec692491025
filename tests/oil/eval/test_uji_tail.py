"""The position-tail breakdown: one cause per scan above the threshold."""

import numpy as np

from oil.eval.uji import load_uji
from oil.eval.uji_tail import tail_breakdown
from tests.oil.eval.test_uji import _synthetic_rows, _write


def test_each_tail_scan_gets_the_first_cause_that_applies(tmp_path):
    d = load_uji(_write(tmp_path / "t.csv", _synthetic_rows(np.random.default_rng(0))))
    train, test = d.subset(np.arange(0, len(d), 2)), d.subset(np.arange(1, len(d), 2)[:6])
    keys = test.space_keys()
    pred = {
        "building": test.building.copy(),
        "floor": test.floor.copy(),
        "xy": np.c_[test.x, test.y],
        "space": keys.astype(object),
    }
    pred["building"][0] = 1 - test.building[0]  # wrong building, far
    pred["xy"][0] += 100
    pred["floor"][1] = 1 - test.floor[1]  # wrong floor, far
    pred["xy"][1] += 30
    # a space 100 m away won (the synthetic buildings stand side by side)
    far = next(k for k in train.space_keys() if k[0] != keys[2][0])
    pred["space"][2] = far
    pred["xy"][2] += 25
    pred["xy"][3] += 21  # right space, blended away
    pred["xy"][4] += 5  # not in the tail
    assert far
    t = tail_breakdown(train, test, pred)
    assert t["n_tail"] == 4 and t["n_placed"] == 6
    assert t["causes"] == {
        "wrong_building": 1,
        "wrong_floor": 1,
        "space_not_in_training": 0,
        "wrong_wing": 1,
        "position_blend": 1,
    }
    assert t["tail"]["n"] == 4 and t["rest"]["n"] == 2
    by_phone = t["by_phone"]
    assert sum(v["n_tail"] for v in by_phone.values()) == 4
    assert sum(v["n_scans"] for v in by_phone.values()) == 6
    n_tail = [v["n_tail"] for v in by_phone.values()]
    assert n_tail == sorted(n_tail, reverse=True)  # the largest share first
