"""Per-device-model calibration learned from a few binds, on UJIIndoorLoc (``oil eval
calibration``).

The service's scheme (server/services/calibration.py): fingerprints are built from every
phone's raw readings, unchanged; each phone model gets one Eq. 4.4 transform onto the scale
of those pooled readings (:func:`oil.localize.calibration.fit_to_fingerprints`), fitted on
its binds where other models measured the same spaces, and the client applies it to its
scans before localizing.

The experiment: the held-out phones of a ``phone`` split (:func:`oil.eval.uji.split`) are
new phone models. Each contributes ``K`` of its binds ((space, user, phone) groups of scans)
used *only* to fit its calibration, never added to the fingerprints; the localizer is
OIL's default (``method="oil"``, fitted once on the training phones' raw scans). So that
every ``K`` is scored on the same scans, the ``max(K)`` groups drawn per phone are removed
from the test set for all ``K``; ``K = 0`` is no calibration.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from oil.eval.uji import (
    UJIData,
    build_db,
    make_localizer,
    metrics,
    reference_scans,
    run_localizer,
    split,
    with_rssi,
)
from oil.localize.calibration import fit_to_fingerprints

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DEFAULT_KS: tuple[int, ...] = (0, 1, 2, 5, 10)
SCHEMES: tuple[str, ...] = ("offset", "linear")
#: Same default as the service (server.services.calibration.MIN_PAIRS).
MIN_PAIRS = 20


def reading_sums(data: UJIData, codes: np.ndarray, n_loc: int) -> tuple[np.ndarray, np.ndarray]:
    """Sum and number of readings per (location code, AP); scans with code < 0 skipped.

    Parameters
    ----------
    data : UJIData
    codes : ndarray of int
        The location code of each scan.
    n_loc : int
        Number of codes.

    Returns
    -------
    sums, counts : ndarray, shape (n_loc, n_aps)

    Examples
    --------
    >>> data = UJIData.example_pairs()  # four binds: phone 7 in space 1, phone 8 in space 2
    >>> sums, counts = reading_sums(data, np.array([0, 0, -1, -1, 1, 1, 1, 1]), 2)
    >>> sums.tolist(), counts.tolist()
    ([[-99.0, -159.0], [-336.0, -182.0]], [[2.0, 2.0], [4.0, 4.0]])
    """
    keep = codes >= 0
    r = data.rssi[keep]
    loc = codes[keep]
    heard = ~np.isnan(r)
    s = np.zeros((n_loc, r.shape[1]))
    c = np.zeros((n_loc, r.shape[1]))
    np.add.at(s, loc, np.where(heard, r, 0.0))
    np.add.at(c, loc, heard)
    return s, c


def draw_groups(test: UJIData, k_max: int, *, seed: int = 0) -> dict[int, list[np.ndarray]]:
    """Per held-out phone, ``k_max`` of its binds (scan index arrays) in random order.

    Parameters
    ----------
    test : UJIData
        The held-out phones' scans.
    k_max : int
    seed : int, default 0

    Returns
    -------
    dict of int to list of ndarray

    Examples
    --------
    >>> data = UJIData.example_pairs()  # four binds: phone 7 in space 1, phone 8 in space 2
    >>> {phone: [g.tolist() for g in groups] for phone, groups in draw_groups(data, 1).items()}
    {7: [[0, 1]], 8: [[4, 5]]}
    """
    rng = np.random.default_rng(seed)
    groups = test.bind_ids()
    out: dict[int, list[np.ndarray]] = {}
    for ph in np.unique(test.phone):
        ids = np.unique(groups[test.phone == ph])
        picked = rng.permutation(ids)[:k_max]
        out[int(ph)] = [np.flatnonzero(groups == g) for g in picked]
    return out


def evaluate_calibration(
    data: UJIData,
    *,
    ks: Sequence[int] = DEFAULT_KS,
    schemes: Sequence[str] = SCHEMES,
    split_seed: int = 0,
    seed: int = 0,
    test_fraction: float = 0.25,
    min_pairs: int = MIN_PAIRS,
    method: str = "oil",
    self_calibration: bool = True,
    shift_db: float = 0.0,
    max_test: int | None = None,
    progress: Callable[[int], Any] | None = None,
) -> dict[str, Any]:
    """Floor hit and errors of the held-out phones against ``K`` calibration binds each.

    Parameters
    ----------
    data : UJIData
    ks, schemes : sequences
        Calibration binds per held-out phone, and Eq. 4.4 schemes ("offset", "linear").
    split_seed, seed, test_fraction : of the phone split and of the binds drawn.
    min_pairs : int
        Fewest (location, AP) pairs a transform is fitted on.
    method : {"oil", "hierarchical"}
        With the training scans as reference scans (as ``oil eval uji``), or fingerprints
        only (what the client runs on the device).
    self_calibration : bool
        False: no per-scan offset search (``rssi_offsets = (0,)``).
    shift_db : float
        Added to every reading of the held-out phones (a stress test beyond the offset
        search's reach; detections are kept as they are).
    max_test, progress : score a random subset of the test scans; call per scan.

    Returns
    -------
    dict
        ``protocol``, ``phones``, ``n_train``, ``n_test`` and ``results``: per (k, scheme)
        the hit rates and errors of :func:`oil.eval.uji.metrics`, the transforms per phone
        ({beta, alpha, n_pairs}) and ``calibrated_phones``.

    Examples
    --------
    >>> doc = evaluate_calibration(UJIData.example_pairs(), ks=(0, 1), schemes=("offset",),
    ...                            test_fraction=0.5, min_pairs=1)
    >>> doc["phones"], doc["n_train"], [(r["k"], r["scheme"]) for r in doc["results"]]
    ([7], 4, [(0, 'none'), (1, 'offset')])
    """
    _check_arguments(ks, schemes, method)
    tr, te = split(data, "phone", test_fraction=test_fraction, seed=split_seed)
    train, test = data.subset(tr), data.subset(te)
    if shift_db:
        test = with_rssi(test, test.rssi + shift_db)
    k_max = max(ks, default=0)
    drawn = draw_groups(test, k_max, seed=seed)
    held, scored = _scored_scans(test, drawn, max_test, seed)
    loc = _fitted_localizer(train, method, self_calibration)
    scale = _FingerprintScale.of(train, test)
    runs = [(0, "none")] + [(k, s) for k in ks if k > 0 for s in schemes]
    results = [
        _score(loc, scored, test, drawn, k, scheme, scale, min_pairs, progress)
        for k, scheme in runs
    ]
    return {
        "protocol": _protocol(
            test_fraction, split_seed, k_max, seed, method, self_calibration, shift_db
        ),
        "method": method,
        "self_calibration": self_calibration,
        "shift_db": shift_db,
        "phones": sorted(int(p) for p in drawn),
        "ks": list(ks),
        "schemes": list(schemes),
        "min_pairs": min_pairs,
        "n_train": len(train),
        "n_test": len(scored),
        "n_calibration_scans": int(held.sum()),
        "results": results,
    }


def _protocol(
    test_fraction: float,
    split_seed: int,
    k_max: int,
    seed: int,
    method: str,
    self_calibration: bool,
    shift_db: float,
) -> str:
    return (
        f"phone split (fraction {test_fraction}, seed {split_seed}); per held-out phone "
        f"K of {k_max} randomly drawn binds (seed {seed}) fit its calibration only; all K "
        f"scored on the remaining test scans; localizer: method {method} on raw training "
        f"scans{'' if self_calibration else ', per-scan offset search off'}"
        f"{f'; held-out phones shifted {shift_db:+g} dB' if shift_db else ''}"
    )


def _scored_scans(
    test: UJIData, drawn: dict[int, list[np.ndarray]], max_test: int | None, seed: int
) -> tuple[np.ndarray, UJIData]:
    """The calibration scans (mask over ``test``) and the test scans scored: the others,
    at most ``max_test`` of them (seeded random subset)."""
    held = np.zeros(len(test), dtype=bool)
    for gs in drawn.values():
        for g in gs:
            held[g] = True
    eval_idx = np.flatnonzero(~held)
    if max_test is not None and max_test < eval_idx.size:
        eval_idx = np.sort(np.random.default_rng(seed).choice(eval_idx, max_test, replace=False))
    return held, test.subset(eval_idx)


def _fitted_localizer(train: UJIData, method: str, self_calibration: bool) -> Any:
    """``method``'s localizer fitted on the raw training scans (``oil``: with them as
    reference scans too); without the per-scan offset search unless ``self_calibration``."""
    from oil.localize.hybrid import HybridLocalizer

    loc = make_localizer(method)
    if not self_calibration:
        loc.rssi_offsets = (0.0,)
    if isinstance(loc, HybridLocalizer):  # method "oil"
        loc.fit(build_db(train), reference_scans(train))
    else:
        loc.fit(build_db(train))
    return loc


@dataclass(frozen=True, slots=True)
class _FingerprintScale:
    """The fingerprint scale: the training phones' readings pooled per (space, AP), and
    the location code of each test scan."""

    n_keys: int
    pool_sum: np.ndarray
    pool_cnt: np.ndarray
    test_codes: np.ndarray

    @classmethod
    def of(cls, train: UJIData, test: UJIData) -> _FingerprintScale:
        keys = np.unique(train.space_keys())
        code_of = {k: i for i, k in enumerate(keys)}
        pool_sum, pool_cnt = reading_sums(train, _codes(train, code_of), len(keys))
        return cls(len(keys), pool_sum, pool_cnt, _codes(test, code_of))


def _calibrated(
    scored: UJIData,
    test: UJIData,
    drawn: dict[int, list[np.ndarray]],
    k: int,
    scheme: str,
    scale: _FingerprintScale,
    min_pairs: int,
) -> tuple[np.ndarray, dict[str, dict[str, float | int]]]:
    """The scored readings with each held-out phone calibrated (Eq. 4.4, ``scheme``) from
    its first ``k`` drawn binds, and each phone's transform."""
    models = {}
    for ph, gs in drawn.items():
        idx = np.concatenate(gs[:k]) if gs[:k] else np.zeros(0, dtype=np.int64)
        sub = test.subset(idx)
        models[str(ph)] = reading_sums(sub, scale.test_codes[idx], scale.n_keys)
    cal = fit_to_fingerprints(
        scale.pool_sum,
        scale.pool_cnt,
        models,
        in_pool=False,
        min_pairs=min_pairs,
        slope=scheme == "linear",
    )
    rssi = scored.rssi.copy()
    for ph in np.unique(scored.phone):
        m = scored.phone == ph
        rssi[m] = cal.transform(rssi[m], str(ph))
    transforms: dict[str, dict[str, float | int]] = {}
    for name in models:
        c = cal.transforms_.get(name)
        transforms[name] = {
            "beta": c.beta if c else 1.0,
            "alpha": c.alpha if c else 0.0,
            "n_pairs": cal.pairs_[name],
            "calibrated": c is not None,
        }
    return rssi, transforms


def _score(
    loc: Any,
    scored: UJIData,
    test: UJIData,
    drawn: dict[int, list[np.ndarray]],
    k: int,
    scheme: str,
    scale: _FingerprintScale,
    min_pairs: int,
    progress: Callable[[int], Any] | None,
) -> dict[str, Any]:
    """One result row: the scored scans localized after calibrating each held-out phone
    from ``k`` of its drawn binds (none for ``k = 0``)."""
    rssi: np.ndarray = scored.rssi
    transforms: dict[str, dict[str, float | int]] = {}
    if k > 0:
        rssi, transforms = _calibrated(scored, test, drawn, k, scheme, scale, min_pairs)
    pred = run_localizer(loc, with_rssi(scored, rssi), progress=progress)
    row: dict[str, Any] = dict(
        metrics(scored, pred["building"], pred["floor"], pred["xy"], pred["space"])
    )
    calibrated = sum(bool(t["calibrated"]) for t in transforms.values())
    row.update(k=k, scheme=scheme, calibrated_phones=calibrated, transforms=transforms)
    return row


def _check_arguments(ks: Sequence[int], schemes: Sequence[str], method: str) -> None:
    """ValueError naming an unknown scheme or method, or a negative K."""
    bad = [s for s in schemes if s not in SCHEMES]
    if bad:
        raise ValueError(f"unknown scheme(s) {bad}; valid: {', '.join(SCHEMES)}")
    if any(k < 0 for k in ks):
        raise ValueError("K must be >= 0")
    if method not in ("oil", "hierarchical"):
        raise ValueError(f"unknown method {method!r}; valid: oil, hierarchical")


def _codes(data: UJIData, code_of: dict[str, int]) -> np.ndarray:
    """Location code of each scan (-1: a space without training data)."""
    return np.array([code_of.get(k, -1) for k in data.space_keys()], dtype=np.int64)


def plot_calibration(doc: dict[str, Any]) -> Figure:
    """Floor hit and mean error against K, one line per scheme (K = 0: no calibration).

    Parameters
    ----------
    doc : dict
        Of :func:`evaluate_calibration`.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> doc = evaluate_calibration(UJIData.example_pairs(), ks=(0, 1), schemes=("offset",),
    ...                            test_fraction=0.5, min_pairs=1)
    >>> plot_calibration(doc)._suptitle.get_text()
    'UJIIndoorLoc phone split, oil: per-model calibration from K binds'
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = next(r for r in doc["results"] if r["k"] == 0)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.6))
    for scheme in doc["schemes"]:
        rows = [base] + [r for r in doc["results"] if r["scheme"] == scheme]
        ks = [r["k"] for r in rows]
        ax1.plot(ks, [100 * r["floor_hit"] for r in rows], "o-", label=scheme)
        ax2.plot(ks, [r["mean_error_m"] for r in rows], "o-", label=scheme)
    ax1.set(xlabel="calibration binds per held-out phone (K)", ylabel="floor hit (%)")
    ax2.set(xlabel="calibration binds per held-out phone (K)", ylabel="mean error (m)")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend()
    title = f"UJIIndoorLoc phone split, {doc.get('method', 'oil')}"
    if not doc.get("self_calibration", True):
        title += " (no per-scan offsets)"
    if doc.get("shift_db"):
        title += f", held-out phones {doc['shift_db']:+g} dB"
    fig.suptitle(title + ": per-model calibration from K binds")
    return fig
