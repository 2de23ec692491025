"""What makes the position tail on UJIIndoorLoc (issue 16): a breakdown of the scans whose
error exceeds a threshold (20 m).

Every tail scan gets one *cause*, the first that applies:

* ``wrong_building`` / ``wrong_floor``: the building or floor decision was wrong (the
  error is then measured across floors, as ``oil eval uji`` does: 2-D);
* ``space_not_in_training``: right floor, but the true reference point has no training
  scans (the localizer cannot name it);
* ``wrong_wing``: right floor, the chosen space's centroid is itself more than the
  threshold from the true position (a far space won the posterior);
* ``position_blend``: right floor and a near space chosen, but the reported position
  (posterior / k-NN blend) lies far away.

and *attributes* compared between the tail and the rest: APs heard, the phone model or
the user absent from training; ``by_phone`` counts the tail per phone model (on UJI one
phone carries most of it, docs/localization.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from oil.eval.uji_data import UJIData

CAUSES = ("wrong_building", "wrong_floor", "space_not_in_training", "wrong_wing", "position_blend")


def _centroids(train: UJIData) -> dict[str, tuple[float, float]]:
    keys = train.space_keys()
    uniq, inv = np.unique(keys, return_inverse=True)
    n = np.bincount(inv)
    cx, cy = np.bincount(inv, weights=train.x) / n, np.bincount(inv, weights=train.y) / n
    return {str(k): (float(x), float(y)) for k, x, y in zip(uniq, cx, cy, strict=True)}


def tail_breakdown(
    train: UJIData, test: UJIData, pred: dict[str, np.ndarray], threshold: float = 20.0
) -> dict[str, Any]:
    """The causes and attributes of the scans with error above ``threshold`` metres.

    Parameters
    ----------
    train, test, pred, threshold : UJIData, UJIData, dict of str to array, float
        Training and test scans; per test scan ``building``, ``floor``, ``xy`` (``space``).

    Returns
    -------
    dict
        ``causes`` (a count per :data:`CAUSES`), the tail's share and mean error,
        attributes of the tail and of the rest, and the tail per phone (``by_phone``).

    Examples
    --------
    >>> d = UJIData.example()  # every scan placed 30 m off, the last on the wrong floor
    >>> pred = {"building": d.building, "floor": np.array([0, 0, 0, 1]), "xy": np.c_[d.x + 30, d.y]}
    >>> list(tail_breakdown(d, d, pred)["causes"].values())  # counts in the order of CAUSES
    [0, 1, 0, 0, 3]
    """
    err = np.hypot(pred["xy"][:, 0] - test.x, pred["xy"][:, 1] - test.y)
    placed = np.isfinite(err)
    tail = placed & (err > threshold)
    b_ok = pred["building"] == test.building
    f_ok = b_ok & (pred["floor"] == test.floor)
    covered = (
        np.isin(test.space_keys(), train.space_keys())
        if test.has_spaces
        else np.ones(len(test), bool)
    )
    cent = _centroids(train)
    space = pred.get("space")
    far_space = np.zeros(len(test), bool)
    if space is not None:
        for i in np.flatnonzero(tail & f_ok):
            c = cent.get(str(space[i]))
            if c is not None:
                far_space[i] = np.hypot(c[0] - test.x[i], c[1] - test.y[i]) > threshold
    cause = np.full(len(test), "", dtype=object)
    rules = (
        ("wrong_building", ~b_ok),
        ("wrong_floor", ~f_ok),
        ("space_not_in_training", ~covered),
        ("wrong_wing", far_space),
        ("position_blend", np.ones(len(test), bool)),
    )
    for name, mask in reversed(rules):
        cause[tail & mask] = name
    n_tail = int(tail.sum())
    return {
        "threshold_m": threshold,
        "n_placed": int(placed.sum()),
        "n_tail": n_tail,
        "tail_share": n_tail / max(int(placed.sum()), 1),
        "causes": {c: int((cause == c).sum()) for c in CAUSES},
        "tail_mean_error_m": float(err[tail].mean()) if n_tail else None,
        "tail_error_share_of_total": float(err[tail].sum() / err[placed].sum()) if n_tail else 0.0,
        "tail": _attributes(train, test, covered, tail),
        "rest": _attributes(train, test, covered, placed & ~tail),
        "by_phone": _by_phone(test, placed, tail),
    }


def _attributes(
    train: UJIData, test: UJIData, covered: np.ndarray, m: np.ndarray
) -> dict[str, float | None]:
    """APs heard, new phone / user and uncovered space shares of the scans ``m``."""
    if not m.any():
        return {"n": 0, "median_aps": None, "share_le_5_aps": None}
    n_aps = np.isfinite(test.rssi[m]).sum(1)
    return {
        "n": int(m.sum()),
        "median_aps": float(np.median(n_aps)),
        "share_le_5_aps": float(np.mean(n_aps <= 5)),
        "share_new_phone": float(np.mean(~np.isin(test.phone[m], train.phone))),
        "share_new_user": float(np.mean(~np.isin(test.user[m], train.user))),
        "share_space_not_in_training": float(np.mean(~covered[m])),
    }


def _by_phone(test: UJIData, placed: np.ndarray, tail: np.ndarray) -> dict[str, dict[str, int]]:
    """Tail and placed scans per phone, the phone with the most tail scans first."""
    phones, n_phone = np.unique(test.phone[placed], return_counts=True)
    tail_phone = {int(p): int((tail & (test.phone == p)).sum()) for p in phones}
    return {
        str(p): {"n_tail": tail_phone[int(p)], "n_scans": int(n)}
        for p, n in sorted(zip(phones, n_phone, strict=True), key=lambda t: -tail_phone[int(t[0])])
    }
