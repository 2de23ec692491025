import numpy as np
import pytest

from oil.motion.metrics import compensate, confusion, report, scores

A, B, C = "Walking,Straight,Flat", "Standing,Straight,Flat", "DoorOpen"


def test_confusion_and_prf_by_hand():
    true = np.array([A, A, A, B, B, C, ""], dtype=object)
    pred = np.array([A, B, A, B, A, C, A], dtype=object)
    classes, cm = confusion(true, pred)
    assert classes == (A, B, C)
    np.testing.assert_array_equal(cm, [[2, 1, 0], [1, 1, 0], [0, 0, 1]])
    s = scores(true, pred)
    np.testing.assert_allclose(s.precision, [2 / 3, 1 / 2, 1])
    np.testing.assert_allclose(s.recall, [2 / 3, 1 / 2, 1])
    np.testing.assert_allclose(s.f, [2 / 3, 1 / 2, 1])
    assert s.weighted("f") == pytest.approx((3 * 2 / 3 + 2 * 0.5 + 1) / 6)
    assert s.macro("f") == pytest.approx((2 / 3 + 0.5 + 1) / 3)


def test_compensation_within_two_frames():
    true = np.array([A] * 5 + [B] * 5, dtype=object)
    pred = np.array([A] * 3 + [B] * 7, dtype=object)  # boundary 2 frames early
    assert (compensate(true, pred) == pred).all()
    r = report(true, pred)
    assert r["f_compensated"] == pytest.approx(1.0)
    assert r["f_uncompensated"] < 1.0
    late = np.array([A] * 8 + [B] * 2, dtype=object)  # 3 frames late: one frame stays wrong
    assert (compensate(true, late) != late).sum() == 1


def test_unlabelled_never_matches():
    true = np.array(["", "", A], dtype=object)
    pred = np.array([B, "", A], dtype=object)
    eff = compensate(true, pred)
    assert eff[0] == ""  # unlabelled frames are excluded, not matched
    assert report(true, pred)["n_frames"] == 1


def test_report_keys():
    r = report(np.array([A, B], dtype=object), np.array([A, A], dtype=object))
    for k in (
        "f_compensated",
        "f_uncompensated",
        "f_macro",
        "precision",
        "recall",
        "per_class",
        "n_frames",
    ):
        assert k in r
    assert r["per_class"][B]["recall"] == 0.0
