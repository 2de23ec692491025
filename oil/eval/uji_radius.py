"""The uncertainty radius on UJIIndoorLoc: fit it on training data only, measure coverage.

:func:`fit_radius_cv` localizes the training file's own scans out of fold — the phone
models are dealt into ``folds`` groups, each group held out in turn from the fingerprints
(and reference scans) — and fits :func:`oil.localize.uncertainty.fit_radius_model` on those
results and their errors. Holding out phones is the held-out data's character (other phones,
later); the test scans of an evaluation are never used. :func:`radius_coverage` then counts
how often the true position lies inside the radius on the test scans.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from oil.eval.uji_data import (
    UJIData,
    build_db,
    make_localizer,
    reference_scans,
    run_localizer_results,
)

if TYPE_CHECKING:
    from oil.localize.naive_bayes import Localization
    from oil.localize.uncertainty import RadiusModel


def out_of_fold(
    train: UJIData,
    method: str = "oil",
    *,
    folds: int = 4,
    max_scans: int = 1200,
    seed: int = 0,
    options: dict[str, Any] | None = None,
    progress: Callable[[int], object] | None = None,
) -> tuple[list[Localization], np.ndarray]:
    """Out-of-fold localizations of ``train``'s scans (phones held out ``folds`` groups at
    a time, at most ``max_scans`` random scans a fold) and their errors (m).

    Holding out whole phones makes the errors those of an unseen device, as the test scans
    of an evaluation are; a radius fitted on them is not fitted on its own training scans.

    Parameters
    ----------
    train : UJIData
        The training scans (the only data used).
    method : str, default="oil"
        The localizer of :func:`~oil.eval.uji_data.make_localizer`; ``"oil"`` is also given
        the fold's training scans as reference scans.
    folds : int, default=4
        Groups of phone models, each held out in turn (fewer if there are fewer phones).
    max_scans : int, default=1200
        At most this many held-out scans localized per fold (seeded random subset).
    seed : int, default=0
        Seed of the phone grouping and of the subsets.
    options : dict or None, default=None
        Keyword arguments of the localizer factory.
    progress : callable or None, default=None
        Called with 1 after every localized scan.

    Returns
    -------
    results : list of Localization
        The localizations, fold after fold.
    errors : ndarray, shape (len(results),)
        The distance from each reported position to the true one (NaN without a position).

    Examples
    --------
    Two phones, each localized from the other's scans (which are in the other space, 10 m
    away):

    >>> d = UJIData.example()
    >>> res, err = out_of_fold(d, "hierarchical", folds=2)
    >>> len(res), err.round(1).tolist()
    (4, [10.5, 9.5, 9.5, 10.5])
    """
    rng = np.random.default_rng(seed)
    phones = rng.permutation(np.unique(train.phone))
    results: list[Localization] = []
    errors: list[np.ndarray] = []
    for f in range(min(folds, phones.size)):
        held = np.isin(train.phone, phones[f::folds])
        fit_part, test_part = (
            train.subset(np.flatnonzero(~held)),
            train.subset(np.flatnonzero(held)),
        )
        if len(fit_part) == 0 or len(test_part) == 0:
            continue
        if len(test_part) > max_scans:
            test_part = test_part.subset(np.sort(rng.choice(len(test_part), max_scans, False)))
        loc = make_localizer(method, **(options or {}))
        if method == "oil":
            loc.fit(build_db(fit_part), reference_scans(fit_part))  # type: ignore[call-arg]
        else:
            loc.fit(build_db(fit_part))
        res = run_localizer_results(loc, test_part, progress=progress)
        xy = np.array([r.position if r.position is not None else (np.nan, np.nan) for r in res])
        results += res
        errors.append(np.hypot(xy[:, 0] - test_part.x, xy[:, 1] - test_part.y))
    return results, np.concatenate(errors) if errors else np.zeros(0)


def fit_radius_cv(
    train: UJIData,
    method: str = "oil",
    *,
    folds: int = 4,
    max_scans: int = 1200,
    seed: int = 0,
    options: dict[str, Any] | None = None,
    levels: Sequence[float] = (0.68, 0.95),
    progress: Callable[[int], object] | None = None,
) -> RadiusModel:
    """A :class:`~oil.localize.uncertainty.RadiusModel` fitted on :func:`out_of_fold`
    localizations of ``train`` (training data only).

    Parameters
    ----------
    train : UJIData
        The training scans.
    method : str, default="oil"
        The localizer whose radius is fitted.
    folds, max_scans, seed, options, progress
        As for :func:`out_of_fold`.
    levels : sequence of float, default=(0.68, 0.95)
        The coverage levels fitted (one quantile regression each).

    Returns
    -------
    RadiusModel
        The radius as a function of each result's features, per level.

    Examples
    --------
    >>> d = UJIData.example()
    >>> m = fit_radius_cv(d, "hierarchical", folds=2)
    >>> m.features, sorted(m.coef)
    (('spread', 'floor_doubt', 'evidence'), [0.68, 0.95])
    """
    from oil.localize.uncertainty import fit_radius_model

    res, err = out_of_fold(
        train,
        method,
        folds=folds,
        max_scans=max_scans,
        seed=seed,
        options=options,
        progress=progress,
    )
    return fit_radius_model(res, err, levels=levels)


def radius_coverage(
    test: UJIData,
    pred: dict[str, Any],
    models: dict[str, RadiusModel | None] | None = None,
    covered: np.ndarray | None = None,
) -> dict[str, Any]:
    """How often the true position lies inside the 68 % / 95 % radius, per model (``None``:
    each result's own, i.e. the localizer's default), over the scans with a position, and
    over those whose space has training data (``covered``); with the median radii.

    Parameters
    ----------
    test : UJIData
        The test scans (their true positions).
    pred : dict
        :func:`~oil.eval.uji_data.run_localizer`'s output: ``"xy"`` and ``"results"``
        (and ``"building"``/``"floor"`` for the floor reliability).
    models : dict of str to RadiusModel or None, default=None
        The radius models compared, by name (default: ``{"default": None}``).
    covered : ndarray of bool or None, default=None
        Per test scan: its space has training scans.

    Returns
    -------
    dict
        ``n`` (scans with a position), per model ``inside_68``/``inside_95``, the median
        radii, ``by_phone`` (:func:`_by_phone`; and ``covered_inside_*``, the fitted model's
        coefficients), and
        ``floor_reliability`` (:func:`floor_reliability`) when floors were predicted.

    Examples
    --------
    >>> from oil.eval.uji_data import run_localizer_results
    >>> d = UJIData.example()  # four scans, two spaces
    >>> loc = make_localizer("hierarchical").fit(build_db(d))
    >>> res = run_localizer_results(loc, d)
    >>> pred = {"xy": np.array([r.position for r in res]), "results": res}
    >>> out = radius_coverage(d, pred)
    >>> out["n"], out["default"]["inside_68"]
    (4, 1.0)
    """
    results = pred["results"]
    err = np.hypot(pred["xy"][:, 0] - test.x, pred["xy"][:, 1] - test.y)
    ok = np.isfinite(err) & np.array([r.position is not None for r in results], dtype=bool)
    out: dict[str, Any] = {"n": int(ok.sum())}
    for name, model in (models or {"default": None}).items():
        block: dict[str, Any] = {}
        insides: dict[str, np.ndarray] = {}
        for level in (0.68, 0.95):
            key = f"{round(level * 100)}"
            r = np.array(
                [
                    (model.radius(x, level) if model is not None else x.radius(level)) or np.nan
                    for x, k in zip(results, ok, strict=True)
                    if k
                ]
            )
            inside = insides[key] = err[ok] <= r
            block[f"inside_{key}"] = float(inside.mean()) if r.size else None
            block[f"median_radius_{key}_m"] = float(np.median(r)) if r.size else None
            if covered is not None and covered[ok].any():
                block[f"covered_inside_{key}"] = float(inside[covered[ok]].mean())
        block["by_phone"] = _by_phone(test.phone[ok], insides)
        if model is not None:
            block["model"] = model.to_dict()
        out[name] = block
    if "floor" in pred and "building" in pred:
        out["floor_reliability"] = floor_reliability(test, pred)
    if test.has_spaces:
        out["device_scale"] = {
            mode: device_scale_coverage(test, pred, mode=mode) for mode in ("binds", "scans")
        }
    return out


def _device_streams(
    test: UJIData, ok: np.ndarray, mode: str, k: int
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per test device (user, phone), in TIMESTAMP order: the scans that "bind" (``mode``
    ``"scans"``: its first ``k`` scans; ``"binds"``: the first scan of each of its first
    ``k`` visits, a visit a run of consecutive scans of one space) and the rest (``"scans"``:
    every later scan; ``"binds"``: from its ``k + 1``-th visit on)."""
    keys = test.space_keys()
    device = test.user.astype(np.int64) * 1000 + test.phone.astype(np.int64)
    out = []
    for d in np.unique(device[ok]):
        idx = np.flatnonzero((device == d) & ok)
        idx = idx[np.argsort(test.timestamp[idx], kind="stable")]
        if mode == "scans":
            binds, rest = idx[:k], idx[k:]
        else:
            starts = np.flatnonzero(np.r_[True, keys[idx][1:] != keys[idx][:-1]])
            binds = idx[starts[:k]]
            rest = idx[starts[k] :] if starts.size > k else idx[:0]
        if binds.size and rest.size:
            out.append((binds, rest))
    return out


def device_scale_coverage(
    test: UJIData,
    pred: dict[str, Any],
    *,
    ks: Sequence[int] = (5, 10, 20),
    mode: str = "binds",
    prior_binds: float | None = None,
) -> dict[str, Any]:
    """Coverage of the radius learned per device from its own binds
    (:class:`~oil.localize.radius_scale.DeviceRadiusScale`): each test device (user, phone)
    "binds" its first ``k`` scans or visits in time order (``mode``, :func:`_device_streams`:
    at a bind the truth is known), and the coverage of its remaining scans is counted with the
    population radius (``before``) and with the device's scale (``after``).

    Parameters
    ----------
    test : UJIData
        The test scans (positions, users, phones, timestamps, spaces).
    pred : dict
        :func:`~oil.eval.uji_data.run_localizer`'s output (``"xy"``, ``"results"``).
    ks : sequence of int, default=(5, 10, 20)
        Binds per device.
    mode : {"binds", "scans"}, default="binds"
        One bind per visit of a space (its first scan), or the first ``k`` scans.
    prior_binds : float or None, default=None
        The scale's shrinkage (None: its default).

    Returns
    -------
    dict
        Per ``k``: ``n`` (scans scored), ``devices``, ``before`` and ``after`` with
        ``inside_68`` / ``inside_95``.

    Examples
    --------
    One device visiting two spaces (two scans each); it binds its first visit:

    >>> from dataclasses import replace
    >>> from oil.eval.uji_data import run_localizer
    >>> d = UJIData.example()  # four scans, two spaces
    >>> d = replace(d, user=np.zeros(4, dtype=int), phone=np.zeros(4, dtype=int))
    >>> pred = run_localizer(make_localizer("hierarchical").fit(build_db(d)), d)
    >>> out = device_scale_coverage(d, pred, ks=(1,))["1"]
    >>> out["n"], out["devices"], out["before"]["inside_68"]
    (2, 1, 1.0)
    """
    from oil.localize.radius_scale import DeviceRadiusScale

    results = pred["results"]
    err = np.hypot(pred["xy"][:, 0] - test.x, pred["xy"][:, 1] - test.y)
    radii = {
        lv: np.array([(r.radius(lv) if r is not None else None) or np.nan for r in results])
        for lv in (0.68, 0.95)
    }
    ok = np.isfinite(err) & np.isfinite(radii[0.68]) & np.isfinite(radii[0.95])
    out: dict[str, Any] = {}
    for k in ks:
        streams = _device_streams(test, ok, mode, k)
        inside: dict[str, list[np.ndarray]] = {}
        for binds, rest in streams:
            sc = DeviceRadiusScale() if prior_binds is None else DeviceRadiusScale(prior_binds)
            for i in binds:
                sc.observe(float(err[i]), {lv: float(r[i]) for lv, r in radii.items()})
            for lv, r in radii.items():
                key = f"{round(lv * 100)}"
                scaled = np.expm1(np.log1p(r[rest]) + sc.shift(lv))
                inside.setdefault(f"before_{key}", []).append(err[rest] <= r[rest])
                inside.setdefault(f"after_{key}", []).append(err[rest] <= scaled)
        cov = {name: float(np.concatenate(v).mean()) for name, v in inside.items()}
        out[str(k)] = {
            "n": int(sum(r.size for _, r in streams)),
            "devices": len(streams),
            **{
                when: {f"inside_{lv}": cov.get(f"{when}_{lv}") for lv in ("68", "95")}
                for when in ("before", "after")
            },
        }
    return out


def _by_phone(phone: np.ndarray, insides: dict[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """Per test phone: its scans and how often each radius held (``inside_68``, ...); the
    coverage of a split is mostly its phones' mix (docs/localization.md)."""
    return {
        str(p): {
            "n": int(m.sum()),
            **{f"inside_{k}": float(v[m].mean()) for k, v in insides.items()},
        }
        for p in np.unique(phone)
        if (m := phone == p).any()
    }


def floor_reliability(
    test: UJIData, pred: dict[str, Any], edges: Sequence[float] = (0.0, 0.5, 0.7, 0.9, 0.99, 1.0)
) -> list[dict[str, Any]]:
    """Does the reported floor probability mean what it says? Per bin of
    ``floor_probability`` (building x floor mass of the chosen floor): the scans, their mean
    reported probability and the share whose building and floor are right.

    Parameters
    ----------
    test : UJIData
        The test scans (their true building and floor).
    pred : dict
        :func:`~oil.eval.uji_data.run_localizer`'s output (``results``, ``building``,
        ``floor``).
    edges : sequence of float, default=(0.0, 0.5, 0.7, 0.9, 0.99, 1.0)
        Bin edges of the probability; the last bin includes 1.

    Returns
    -------
    list of dict
        One row per non-empty bin: ``bin``, ``n``, ``mean_probability``, ``floor_hit``.

    Examples
    --------
    >>> d = UJIData.example()
    >>> loc = make_localizer("hierarchical").fit(build_db(d))
    >>> from oil.eval.uji_data import run_localizer
    >>> rows = floor_reliability(d, run_localizer(loc, d))
    >>> sum(r["n"] for r in rows), rows[-1]["floor_hit"]
    (4, 1.0)
    """
    p = np.array(
        [
            np.nan
            if r is None or r.floor_probability is None
            else r.floor_probability * (r.building_probability or 1.0)
            for r in pred["results"]
        ]
    )
    p = np.clip(p, 0.0, 1.0)
    hit = (pred["building"] == test.building) & (pred["floor"] == test.floor)
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        m = np.isfinite(p) & (p >= lo) & ((p < hi) if hi < 1.0 else (p <= hi))
        if m.any():
            rows.append(
                {
                    "bin": [lo, hi],
                    "n": int(m.sum()),
                    "mean_probability": float(p[m].mean()),
                    "floor_hit": float(hit[m].mean()),
                }
            )
    return rows
