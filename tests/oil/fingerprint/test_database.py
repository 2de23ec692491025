import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oil.fingerprint.database import FingerprintDB

scan_st = st.dictionaries(st.sampled_from(["a", "b", "c", "d"]), st.integers(-100, -20), max_size=4)
bind_st = st.tuples(st.sampled_from(["s1", "s2", "s3"]), st.lists(scan_st, min_size=1, max_size=5))


def _state(db: FingerprintDB) -> dict:
    return {
        s: (db.space(s).n_scans, {a: r.tolist() for a, r in sorted(db.space(s).counts.items())})
        for s in sorted(db.space_ids)
    }


@settings(max_examples=30, deadline=None)
@given(binds=st.lists(bind_st, min_size=1, max_size=6))
def test_incremental_equals_batch(binds) -> None:
    inc = FingerprintDB()
    for space, scans in binds:
        inc.add_scans(space, scans)
    batch = FingerprintDB()
    by_space: dict[str, list] = {}
    for space, scans in binds:
        by_space.setdefault(space, []).extend(scans)
    for space, scans in by_space.items():
        batch.add_scans(space, scans)
    assert _state(inc) == _state(batch)
    ai, ab = inc.to_arrays(), batch.to_arrays()
    oi = {
        (ai.space_ids[s], ai.ap_ids[a]): c.tolist()
        for s, a, c in zip(ai.pair_space, ai.pair_ap, ai.counts, strict=True)
    }
    ob = {
        (ab.space_ids[s], ab.ap_ids[a]): c.tolist()
        for s, a, c in zip(ab.pair_space, ab.pair_ap, ab.counts, strict=True)
    }
    assert oi == ob


def test_adding_a_bind_touches_only_its_space() -> None:
    db = FingerprintDB()
    db.add_scans("s1", [{"a": -50}])
    db.add_scans("s2", [{"a": -70, "b": -80}])
    before = _state(db)["s1"], db.space("s1").version
    db.add_scans("s2", [{"b": -81}])
    assert (_state(db)["s1"], db.space("s1").version) == before
    assert db.space("s2").version == db.version == 3
    assert db.space("s2").n_scans == 2
    assert db.changed_since(2) == (["s2"], [])


def test_matrix_and_positions() -> None:
    db = FingerprintDB()
    m = np.array([[-60.0, np.nan], [-62.4, -90.0]])
    db.add_matrix("s", m, ["a", "b"], positions=[(0.0, 0.0), (2.0, 4.0)])
    fp = db.space("s")
    assert fp.n_scans == 2 and fp.centroid == (1.0, 2.0)
    assert fp.counts["a"].sum() == 2 and fp.counts["b"].sum() == 1
    assert fp.counts["a"][db.grid.index(-62)] == 1
    db.set_space_info("s", position=(5.0, 5.0), building="B", floor="2")
    arr = db.to_arrays()
    assert arr.positions.tolist() == [[5.0, 5.0]] and arr.floors == ("2",)
    assert arr.ap_ptr.tolist() == [0, 1, 2]
    with pytest.raises(ValueError):
        db.add_matrix("s", m, ["a"])


def test_remove_space() -> None:
    db = FingerprintDB()
    db.add_scans("s1", [{"a": -50}])
    db.add_scans("s2", [{"a": -50}])
    db.remove_space("s1")
    assert "s1" not in db and db.changed_since(2) == ([], ["s1"])
