"""Cross-device evaluation on the UJIIndoorLoc phones (thesis §4.4-4.5, Figs. 4-2, 4-4, 4-7, 4-8).

A *device* is a (USERID, PHONEID) pair: each user carried one phone, and a few users
carried the same phone model (PHONEID 14: users 1, 9 and 16), which gives same-model pairs
like the thesis's two N810 tablets. For an ordered pair (training device T, test device S)
the localizer is trained on T's scans only and tested on S's scans taken in the spaces T
also measured (co-located data); the error of a scan is the distance from its position
to the centroid of the space the localizer picks (the thesis's "distance from the correct
room"), in the data set's Mercator metres.

* Fig. 4-2: Gaussian estimator, Gaussian after the pairwise linear transform of Eq. 4.4
  (fitted S -> T on co-located means, pairs > 20 dB apart excluded), KDE with a 4 dB kernel;
  per test device for one training device.
* Fig. 4-4: error against the kernel width 0-10 dB (0 = histogram) and Gaussian, for
  same-model and different-model pairs.
* Fig. 4-7: detection (Eq. 4.2), strength (Eq. 2.4) and hybrid (Eq. 4.3, alpha = 1).
* Fig. 4-8: KL divergence of detection (Eq. 4.6, per co-located location) vs the error.

UJIIndoorLoc has no co-located same-model pair (the three PHONEID 14 users measured
disjoint spaces), so the homogeneous reference is the *same device*: the earlier half of
each of its binds' scans trains, the later half tests.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from oil.eval.figures import save_figure
from oil.eval.uji import UJIData, build_db, run_localizer
from oil.fingerprint.estimators import EstimatorConfig
from oil.localize.calibration import fit_pairwise
from oil.localize.divergence import detection_rates, device_divergence
from oil.localize.naive_bayes import NaiveBayesLocalizer

KERNEL_WIDTHS: tuple[float, ...] = tuple(float(w) for w in range(11))
GROUPS: tuple[str, ...] = ("same_device", "same_model", "different_model")
_FEATURES = ("detection", "strength", "hybrid")


@dataclass(frozen=True)
class Device:
    """One device of UJIIndoorLoc: a (user, phone) pair, as the thesis's §4.2 compares them.

    Parameters
    ----------
    user, phone : int
        UJI's USERID and PHONEID.

    Examples
    --------
    >>> Device(1, 7).name
    'u1/p7'
    """

    user: int
    phone: int

    @property
    def name(self) -> str:
        """``u{user}/p{phone}``."""
        return f"u{self.user}/p{self.phone}"


def devices(data: UJIData) -> list[Device]:
    """The devices of ``data``, sorted by user then phone.

    Parameters
    ----------
    data : UJIData

    Returns
    -------
    list of Device

    Examples
    --------
    >>> data = UJIData.example_pairs()  # users 1, 2 with phone 7 in space 1, phone 8 in 2
    >>> [d.name for d in devices(data)]
    ['u1/p7', 'u1/p8', 'u2/p7', 'u2/p8']
    """
    pairs = np.unique(np.c_[data.user, data.phone], axis=0)
    return [Device(int(u), int(p)) for u, p in pairs]


def colocated_pairs(
    data: UJIData, *, min_spaces: int = 10, min_test_scans: int = 50
) -> list[tuple[Device, Device, np.ndarray]]:
    """Ordered (train, test, shared space keys) pairs with enough co-located data.

    Parameters
    ----------
    data : UJIData
    min_spaces : int, default 10
        Spaces both devices measured.
    min_test_scans : int, default 50
        The test device's scans in those spaces.

    Returns
    -------
    list of (Device, Device, ndarray of str)

    Examples
    --------
    >>> data = UJIData.example_pairs()  # users 1, 2 with phone 7 in space 1, phone 8 in 2
    >>> pairs = colocated_pairs(data, min_spaces=1, min_test_scans=1)
    >>> [(t.name, s.name, shared.tolist()) for t, s, shared in pairs][:2]
    [('u1/p7', 'u2/p7', ['0/0/1/1']), ('u1/p8', 'u2/p8', ['0/0/2/1'])]
    """
    keys = data.space_keys()
    devs = devices(data)
    spaces = {d: set(keys[(data.user == d.user) & (data.phone == d.phone)]) for d in devs}
    out = []
    for t, s in itertools.permutations(devs, 2):
        shared = spaces[t] & spaces[s]
        if len(shared) < min_spaces:
            continue
        n_test = int(
            np.sum((data.user == s.user) & (data.phone == s.phone) & np.isin(keys, list(shared)))
        )
        if n_test >= min_test_scans:
            out.append((t, s, np.array(sorted(shared))))
    return out


def _mask(data: UJIData, d: Device, shared: np.ndarray | None = None) -> np.ndarray:
    m = (data.user == d.user) & (data.phone == d.phone)
    if shared is not None:
        m &= np.isin(data.space_keys(), shared)
    return np.flatnonzero(m)


def _mean_error(loc: NaiveBayesLocalizer, test: UJIData) -> float:
    pred = run_localizer(loc, test)
    err = np.hypot(pred["xy"][:, 0] - test.x, pred["xy"][:, 1] - test.y)
    return float(np.nanmean(err))


def self_split(data: UJIData, dev: Device) -> tuple[np.ndarray, np.ndarray]:
    """Same-device reference: the earlier half of each bind's scans vs the later half.

    Parameters
    ----------
    data : UJIData
    dev : Device

    Returns
    -------
    train, test : ndarray of int
        Scan indices.

    Examples
    --------
    >>> data = UJIData.example_pairs()  # users 1, 2 with phone 7 in space 1, phone 8 in 2
    >>> [idx.tolist() for idx in self_split(data, Device(1, 7))]  # its bind's two scans
    [[0], [1]]
    """
    idx = _mask(data, dev)
    binds = data.bind_ids()[idx]
    order = np.lexsort((data.timestamp[idx], binds))
    idx, binds = idx[order], binds[order]
    start = np.r_[0, np.flatnonzero(np.diff(binds)) + 1]
    size = np.diff(np.r_[start, len(idx)])
    rank = np.arange(len(idx)) - np.repeat(start, size)
    early = rank < np.repeat(size, size) / 2
    return idx[early], idx[~early]


def evaluate_pair(
    data: UJIData,
    train_dev: Device,
    test_dev: Device,
    shared: np.ndarray,
    *,
    kernel_widths: tuple[float, ...] = KERNEL_WIDTHS,
    max_test: int = 300,
    seed: int = 0,
    indices: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[str, Any]:
    """Every configuration of Figs. 4-2, 4-4, 4-7 on one ordered device pair.

    Parameters
    ----------
    data : UJIData
    train_dev, test_dev, shared : Device, Device and the space keys both measured
    kernel_widths : tuple of float (Fig. 4-4's KDE widths, dB)
    max_test, seed : int
        Test scans localized per configuration (300), drawn with ``seed`` (0).
    indices : (ndarray, ndarray), optional
        The (train, test) scans instead (the same-device reference).

    Returns
    -------
    dict
        The pair, its group, and the mean error of each configuration (``kde`` per width,
        ``hist``, ``gauss``, ``gauss_linear``, ``features``), ``kl``, ``linear``.

    Examples
    --------
    >>> data = UJIData.example_pairs()  # users 1, 2 with phone 7 in space 1, phone 8 in 2
    >>> train_dev, test_dev, shared = colocated_pairs(data, min_spaces=1, min_test_scans=1)[0]
    >>> r = evaluate_pair(data, train_dev, test_dev, shared, kernel_widths=(0.0, 4.0))
    >>> r["group"], r["kde"], r["hist"]
    ('same_model', {'0.0': 1.0, '4.0': 1.0}, 1.0)
    """
    tr_idx, te_idx = (
        indices if indices is not None else (_mask(data, train_dev), _mask(data, test_dev, shared))
    )
    if len(te_idx) > max_test:
        te_idx = np.sort(np.random.default_rng(seed).choice(te_idx, max_test, replace=False))
    train = data.subset(tr_idx)
    test = data.subset(te_idx)
    db = build_db(train)
    arr = db.to_arrays()
    group = (
        "same_device"
        if train_dev == test_dev
        else ("same_model" if train_dev.phone == test_dev.phone else "different_model")
    )
    res: dict[str, Any] = {
        "train": train_dev.name,
        "test": test_dev.name,
        "group": group,
        "n_spaces": len(shared),
        "n_test": len(test),
    }

    def nb(
        features: str = "strength", est: EstimatorConfig | None = None, alpha: float = 1.0
    ) -> NaiveBayesLocalizer:
        return _fit_nb(arr, features, est, alpha)

    res["kde"] = {
        str(w): _mean_error(nb(est=EstimatorConfig(kind="kde", kernel_width=w)), test)
        for w in kernel_widths
    }
    res["hist"] = res["kde"].get("0.0", _mean_error(nb(est=EstimatorConfig(kind="hist")), test))
    gauss = nb(est=EstimatorConfig(kind="gauss"))
    res["gauss"] = _mean_error(gauss, test)
    res["gauss_linear"], res["linear"] = _gauss_linear(gauss, train, test, shared)
    kde4 = EstimatorConfig(kind="kde", kernel_width=4.0)
    res["features"] = {
        "detection": _mean_error(nb("detection", kde4), test),
        "strength": res["kde"].get("4.0", _mean_error(nb("strength", kde4), test)),
        "hybrid": _mean_error(nb("hybrid", kde4, alpha=1.0), test),
    }
    res["kl"] = _detection_divergence(train, test, shared)
    return res


def _fit_nb(
    arr: Any, features: str, est: EstimatorConfig | None, alpha: float
) -> NaiveBayesLocalizer:
    """The top-1 localizer of one configuration, every scan answered (no evidence floor)."""
    return NaiveBayesLocalizer(
        features,  # type: ignore[arg-type]
        alpha=alpha,
        estimator=est,
        top_k=1,
        min_evidence=-np.inf,
    ).fit(arr)


def _gauss_linear(
    gauss: NaiveBayesLocalizer, train: UJIData, test: UJIData, shared: np.ndarray
) -> tuple[float, dict[str, Any]]:
    """Eq. 4.4: the test device's readings moved onto the training device's scale (fitted on
    the co-located spaces), then localized by the Gaussian; (mean error, the fit)."""
    codes = {k: i for i, k in enumerate(shared)}
    skeys, tkeys = test.space_keys(), train.space_keys()
    tr_in = np.isin(tkeys, shared)
    cal = fit_pairwise(
        test.rssi,
        np.array([codes[k] for k in skeys]),
        train.rssi[tr_in],
        np.array([codes[k] for k in tkeys[tr_in]]),
    )
    moved = UJIData(
        cal.apply(test.rssi),
        test.ap_ids,
        test.x,
        test.y,
        test.floor,
        test.building,
        test.space,
        test.relpos,
        test.user,
        test.phone,
        test.timestamp,
    )
    fit = {
        "beta": cal.beta,
        "alpha": cal.alpha,
        "n_pairs": cal.n_pairs,
        "residual_db": cal.residual_db,
    }
    return _mean_error(gauss, moved), fit


def _detection_divergence(train: UJIData, test: UJIData, shared: np.ndarray) -> float:
    """Eq. 4.6 over the co-located locations, per location (so pairs are comparable)."""
    codes = {k: i for i, k in enumerate(shared)}
    skeys, tkeys = test.space_keys(), train.space_keys()
    tr_in = np.isin(tkeys, shared)
    n_loc = len(shared)
    ps = detection_rates(test.rssi, np.array([codes[k] for k in skeys]), n_loc)
    pt = detection_rates(train.rssi[tr_in], np.array([codes[k] for k in tkeys[tr_in]]), n_loc)
    return float(device_divergence(ps, pt) / n_loc)


def _pearson(x: list[float], y: list[float]) -> float | None:
    if len(x) < 3 or np.std(x) == 0 or np.std(y) == 0:
        return None
    return float(np.corrcoef(x, y)[0, 1])


def summarise(
    pairs: list[dict[str, Any]], kernel_widths: tuple[float, ...] = KERNEL_WIDTHS
) -> dict[str, Any]:
    """Means per group (same / different model) and the thesis's findings, checked.

    Parameters
    ----------
    pairs : list of dict
        Of :func:`evaluate_pair`.
    kernel_widths : tuple of float

    Returns
    -------
    dict
        Per group the mean errors; ``kl_error_correlation``; ``findings`` (best kernel
        width, wide kernel beats histogram and Gaussian, ...) when different-model pairs
        exist.

    Examples
    --------
    >>> data = UJIData.example_pairs()  # users 1, 2 with phone 7 in space 1, phone 8 in 2
    >>> t, s, shared = colocated_pairs(data, min_spaces=1, min_test_scans=1)[0]
    >>> out = summarise([evaluate_pair(data, t, s, shared, kernel_widths=(4.0,))], (4.0,))
    >>> out["same_model"]["n_pairs"], out["same_model"]["kde"], out["findings"]
    (1, {'4.0': 1.0}, {})
    """
    out: dict[str, Any] = {}
    for group in GROUPS:
        ps = [p for p in pairs if p["group"] == group]
        if not ps:
            continue
        g: dict[str, Any] = {"n_pairs": len(ps)}
        g["kde"] = {str(w): float(np.mean([p["kde"][str(w)] for p in ps])) for w in kernel_widths}
        g["hist"] = float(np.mean([p["hist"] for p in ps]))
        g["gauss"] = float(np.mean([p["gauss"] for p in ps]))
        g["gauss_linear"] = float(np.mean([p["gauss_linear"] for p in ps]))
        g["features"] = {
            f: float(np.mean([p["features"][f] for p in ps]))
            for f in ("detection", "strength", "hybrid")
        }
        out[group] = g
    cross = [p for p in pairs if p["group"] != "same_device"]
    kl = [p["kl"] for p in cross]
    out["kl_error_correlation"] = {
        f: _pearson(kl, [p["features"][f] for p in cross])
        for f in ("detection", "strength", "hybrid")
    }
    diff = out.get("different_model")
    findings: dict[str, Any] = {}
    if diff:
        wide = {w: e for w, e in diff["kde"].items() if float(w) >= 3.0}
        best_w = min(diff["kde"], key=diff["kde"].get)
        findings["best_kernel_width_db"] = float(best_w)
        findings["wide_kernel_beats_hist_and_gauss"] = bool(wide) and min(wide.values()) < min(
            diff["hist"], diff["gauss"]
        )
        findings["linear_transform_helps_gauss"] = diff["gauss_linear"] < diff["gauss"]
        f = diff["features"]
        findings["detection_features_hurt"] = (
            f["detection"] > f["strength"] and f["hybrid"] > f["strength"]
        )
    out["findings"] = findings
    return out


def run(
    data: UJIData,
    *,
    max_pairs: int | None = 40,
    kernel_widths: tuple[float, ...] = KERNEL_WIDTHS,
    max_test: int = 300,
    progress: Callable[[int], object] | None = None,
) -> dict[str, Any]:
    """Evaluate up to ``max_pairs`` ordered cross-device pairs (most co-located spaces first)
    plus the same-device reference of every training device involved.

    Parameters
    ----------
    data : UJIData
    max_pairs : int, optional
    kernel_widths, max_test : as :func:`evaluate_pair`.
    progress : callable, optional
        Called with 1 after each pair.

    Returns
    -------
    dict
        As :func:`run_pairs`.

    Examples
    --------
    Too few co-located spaces in the toy data for a pair (10 by default):

    >>> run(UJIData.example_pairs())["pairs"]
    []
    """
    return run_pairs(
        data,
        plan(data, max_pairs=max_pairs),
        kernel_widths=kernel_widths,
        max_test=max_test,
        progress=progress,
    )


def plan(data: UJIData, *, max_pairs: int | None = 40) -> list[tuple[Device, Device, np.ndarray]]:
    """The pairs :func:`run` evaluates: cross-device pairs, then same-device references.

    Parameters
    ----------
    data : UJIData
    max_pairs : int, optional
        Cross-device pairs kept, most co-located spaces first.

    Returns
    -------
    list of (Device, Device, ndarray of str)

    Examples
    --------
    >>> plan(UJIData.example_pairs(), max_pairs=2)  # no pair shares 10 spaces
    []
    """
    cand = sorted(colocated_pairs(data), key=lambda c: -len(c[2]))
    if max_pairs is not None:
        cand = cand[:max_pairs]
    keys = data.space_keys()
    selfs = []
    for dev in sorted({c[0] for c in cand}, key=lambda d: d.name):
        selfs.append((dev, dev, np.array(sorted(set(keys[_mask(data, dev)])))))
    return cand + selfs


def run_pairs(
    data: UJIData,
    pairs: list[tuple[Device, Device, np.ndarray]],
    *,
    kernel_widths: tuple[float, ...] = KERNEL_WIDTHS,
    max_test: int = 300,
    progress: Callable[[int], object] | None = None,
) -> dict[str, Any]:
    """Evaluate the given (train, test, shared) pairs; a pair of one device is its
    same-device reference (:func:`self_split`).

    Parameters
    ----------
    data : UJIData
    pairs : list of (Device, Device, ndarray of str)
    kernel_widths, max_test, progress : as :func:`run`.

    Returns
    -------
    dict
        ``pairs`` (of :func:`evaluate_pair`), ``summary`` (of :func:`summarise`) and
        ``kernel_widths``.

    Examples
    --------
    >>> data = UJIData.example_pairs()  # users 1, 2 with phone 7 in space 1, phone 8 in 2
    >>> me = Device(1, 7)
    >>> pairs = colocated_pairs(data, min_spaces=1, min_test_scans=1)[:1]
    >>> res = run_pairs(data, pairs + [(me, me, np.array(["0/0/1/1"]))], kernel_widths=(4.0,))
    >>> [p["group"] for p in res["pairs"]]
    ['same_model', 'same_device']
    """
    results = []
    for t, s, shared in pairs:
        idx = self_split(data, t) if t == s else None
        results.append(
            evaluate_pair(
                data, t, s, shared, kernel_widths=kernel_widths, max_test=max_test, indices=idx
            )
        )
        if progress is not None:
            progress(1)
    return {
        "pairs": results,
        "summary": summarise(results, kernel_widths),
        "kernel_widths": list(kernel_widths),
    }


def plot(result: dict[str, Any], out_dir: str | Path) -> list[Path]:
    """Figures 4-2, 4-4, 4-7 and 4-8 as PNGs in ``out_dir``; returns the paths.

    Parameters
    ----------
    result : dict
        Of :func:`run` or :func:`run_pairs`.
    out_dir : str or Path

    Returns
    -------
    list of Path

    Examples
    --------
    >>> import tempfile
    >>> data = UJIData.example_pairs()  # users 1, 2 with phone 7 in space 1, phone 8 in 2
    >>> me = Device(1, 7)
    >>> pairs = colocated_pairs(data, min_spaces=1, min_test_scans=1)[:1]
    >>> res = run_pairs(data, pairs + [(me, me, np.array(["0/0/1/1"]))], kernel_widths=(4.0,))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     paths = plot(res, d)
    >>> len(paths), paths[1].name
    (4, 'fig4_4_kernel_width.png')
    """
    import matplotlib

    matplotlib.use("Agg")

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pairs = result["pairs"]
    summ = result["summary"]
    return [
        _plot_fig4_2(pairs, out),
        _plot_fig4_4(summ, result["kernel_widths"], out),
        _plot_fig4_7(summ, out),
        _plot_fig4_8(pairs, summ, out),
    ]


def _cross_pairs(pairs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The pairs of two different devices (all pairs when there are none)."""
    return [p for p in pairs if p["group"] != "same_device"] or pairs


def _plot_fig4_2(pairs: list[dict[str, Any]], out: Path) -> Path:
    """Fig. 4-2: one training device (the one with most pairs), per test device."""
    import matplotlib.pyplot as plt

    trains = [p["train"] for p in _cross_pairs(pairs)]
    t0 = max(sorted(set(trains)), key=trains.count)
    ps = [p for p in pairs if p["train"] == t0]
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(ps)), 4))
    x = np.arange(len(ps))
    kde_key = "4.0" if "4.0" in ps[0]["kde"] else list(ps[0]["kde"])[-1]
    for j, (lab, vals) in enumerate(
        [
            ("Gaussian", [p["gauss"] for p in ps]),
            ("Gaussian + linear (Eq. 4.4)", [p["gauss_linear"] for p in ps]),
            (f"KDE {float(kde_key):g} dB", [p["kde"][kde_key] for p in ps]),
        ]
    ):
        ax.bar(x + (j - 1) * 0.27, vals, 0.27, label=lab)
    ax.set_xticks(
        x, [p["test"] + (" (self)" if p["group"] == "same_device" else "") for p in ps], rotation=30
    )
    ax.set_ylabel("mean error (m)")
    ax.set_title(f"Fig. 4-2 on UJIIndoorLoc: trained on {t0}")
    ax.legend()
    return save_figure(fig, out / "fig4_2_linear_transform.png")


def _plot_fig4_4(summ: dict[str, Any], widths: list[float], out: Path) -> Path:
    """Fig. 4-4: error against the kernel width, per group, with the Gaussian as a line."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for group, style in (("same_device", "o-"), ("same_model", "^-"), ("different_model", "s-")):
        g = summ.get(group)
        if not g:
            continue
        line = ax.plot(
            widths,
            [g["kde"][str(float(w))] for w in widths],
            style,
            label=f"KDE, {group.replace('_', ' ')} ({g['n_pairs']} pairs)",
        )
        ax.axhline(
            g["gauss"],
            ls="--",
            color=line[0].get_color(),
            label=f"Gaussian, {group.replace('_', ' ')}",
        )
    ax.set_xlabel("kernel width (dB); 0 = histogram")
    ax.set_ylabel("mean error (m)")
    ax.set_title("Fig. 4-4 on UJIIndoorLoc: kernel width across devices")
    ax.legend(fontsize=8)
    return save_figure(fig, out / "fig4_4_kernel_width.png")


def _plot_fig4_7(summ: dict[str, Any], out: Path) -> Path:
    """Fig. 4-7: the three feature models, per group."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    groups = [g for g in GROUPS if g in summ]
    wbar = 0.8 / max(len(groups), 1)
    for j, group in enumerate(groups):
        ax.bar(
            np.arange(3) + (j - (len(groups) - 1) / 2) * wbar,
            [summ[group]["features"][f] for f in _FEATURES],
            wbar,
            label=group.replace("_", " "),
        )
    ax.set_xticks(np.arange(3), ["AP detection (4.2)", "signal strength (2.4)", "both (4.3, α=1)"])
    ax.set_ylabel("mean error (m)")
    ax.set_title("Fig. 4-7 on UJIIndoorLoc: feature models")
    ax.legend()
    return save_figure(fig, out / "fig4_7_features.png")


def _plot_fig4_8(pairs: list[dict[str, Any]], summ: dict[str, Any], out: Path) -> Path:
    """Fig. 4-8: KL divergence of detection against the error, per feature model."""
    import matplotlib.pyplot as plt

    cross = _cross_pairs(pairs)
    fig, ax = plt.subplots(figsize=(6, 4))
    kl = [p["kl"] for p in cross]
    for f, mk in zip(_FEATURES, "o^s", strict=True):
        r = summ["kl_error_correlation"].get(f)
        lab = f"{f} (r = {r:.2f})" if r is not None else f
        ax.scatter(kl, [p["features"][f] for p in cross], marker=mk, alpha=0.7, label=lab)
    ax.set_xlabel("KL divergence of detection per location (Eq. 4.6, nats)")
    ax.set_ylabel("mean error (m)")
    ax.set_title("Fig. 4-8 on UJIIndoorLoc: detection divergence vs error")
    ax.legend(fontsize=8)
    return save_figure(fig, out / "fig4_8_kl_vs_error.png")
