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


def test_report_values_by_hand():
    # truth A, B; predicted A, A. Compensated, frame 1's A counts as correct (A is true
    # one frame away), so the effective truth is A, A; supports stay the true 1 and 1.
    r = report(np.array([A, B], dtype=object), np.array([A, A], dtype=object))
    # classes by true frequency, ties by name: B ("Standing...") before A ("Walking...")
    assert (r["n_frames"], r["tolerance_frames"], r["classes"]) == (2, 2, [B, A])
    assert r["confusion"] == [[0, 1], [0, 1]]
    # uncompensated: A precision 1/2, recall 1, F 2/3; B 0, 0, 0
    assert r["precision_uncompensated"] == pytest.approx(0.25)
    assert r["recall_uncompensated"] == pytest.approx(0.5)
    assert r["f_uncompensated"] == r["f_macro_uncompensated"] == pytest.approx(1 / 3)
    assert r["accuracy"] == 0.5
    # compensated: A precision 1, recall 1, F 1; B 0, 0, 0
    assert (r["precision"], r["recall"]) == (pytest.approx(0.5), pytest.approx(0.5))
    assert r["f_compensated"] == r["f_macro"] == pytest.approx(0.5)
    assert r["accuracy_compensated"] == 1.0
    assert r["per_class"][A] == pytest.approx(
        {
            "support": 1,
            "precision": 1.0,
            "recall": 1.0,
            "f": 1.0,
            "precision_uncompensated": 0.5,
            "recall_uncompensated": 1.0,
            "f_uncompensated": 2 / 3,
        }
    )
    assert r["per_class"][B]["recall"] == 0.0 and r["per_class"][B]["support"] == 1
    # a class only predicted (support 0) is listed; one neither true nor predicted is not
    r2 = report(np.array([A, A], dtype=object), np.array([A, C], dtype=object), tolerance=0)
    assert set(r2["per_class"]) == {A, C} and r2["per_class"][C]["support"] == 0
    assert r2["accuracy"] == r2["accuracy_compensated"] == 0.5
