"""Chapter-3 evaluations: erroneous-bind filtering (Figs. 3-7, 3-8) and prompting (Fig. 3-6).

Organic stream from UJIIndoorLoc: each (building, floor, space, relative position, user,
phone) group of scans is one bind, replayed in random order. With probability ``p_error``
a bind's space is replaced by a wrong one — ``"building"``: uniformly from the other
spaces of the same building (the thesis's "random location"); ``"floor"``: from the
same floor. Each bind's scans are split alternately: even-ranked scans form the bind vector
the filter sees and the fingerprint, odd-ranked scans are held out to measure localization
accuracy (Fig. 3-8) against the *true* space (``held_out="binds"``, the default); with
``held_out="whole"`` the test scans are instead all scans of a seeded random share of
whole binds that never enter the stream (:func:`organic_binds`).

Precision = rejected binds that are erroneous / rejected binds; recall = erroneous binds
rejected / erroneous binds (positive = erroneous bind rejected), from the statuses after
the whole stream; the curve over rounds uses the statuses at each round.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np

from oil.eval.figures import save_figure
from oil.eval.uji import UJIData, load_uji
from oil.organic.bind_filter import BindFilter
from oil.organic.bind_store import BindStore, neighbour_graph
from oil.organic.bind_vector import bind_vectors

ERROR_MODELS = ("building", "floor")
HELD_OUT = ("binds", "whole")


# ---------------------------------------------------------------------------------------
# Data: binds from UJIIndoorLoc
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class OrganicBinds:
    """Binds as rows: vectors (train half), held-out scans, and labels.

    ``space`` indexes ``space_names``; ``space_xy``/``space_floor``/``space_group`` describe
    spaces (group = building). ``test_rssi`` rows are held-out scans (NaN = unheard) with
    their true space ``test_space``. Built by :func:`organic_binds`.

    Parameters
    ----------
    vectors : ndarray, shape (n_binds, n_aps)
        Bind vectors (§3.2.1) of the stream's binds.
    space, user, device : ndarray, shape (n_binds,)
        True space index, user and phone of each bind.
    space_names : tuple of str
    space_xy, space_floor, space_group : ndarray, one row per space
        Centroid (m), floor key and group (building).
    train_rssi, train_bind : ndarray
        Fingerprint scans (NaN = unheard) and the bind of each.
    test_rssi, test_space : ndarray
        Held-out scans and their true space.
    ap_ids : tuple of str

    Examples
    --------
    >>> uji = UJIData.example()  # four scans, four binds (one per user and phone)
    >>> data = organic_binds(uji)
    >>> data.n_binds, data.space_names, data.space.tolist()
    (4, ('0/0/1/1', '0/0/2/1'), [0, 0, 1, 1])
    >>> data.space_xy.tolist()
    [[0.5, 0.0], [10.5, 0.0]]
    """

    vectors: np.ndarray
    space: np.ndarray
    user: np.ndarray
    device: np.ndarray
    space_names: tuple[str, ...]
    space_xy: np.ndarray
    space_floor: np.ndarray
    space_group: np.ndarray
    train_rssi: np.ndarray
    train_bind: np.ndarray
    test_rssi: np.ndarray
    test_space: np.ndarray
    ap_ids: tuple[str, ...] = ()

    @property
    def n_binds(self) -> int:
        """Number of binds in the stream."""
        return len(self.vectors)


def _whole_binds_held_out(
    bind_space: np.ndarray, fraction: float, rng: np.random.Generator
) -> np.ndarray:
    """Bool per bind: ``round(fraction * binds)`` binds taken in a random order, skipping any
    whose space would be left without a bind in the stream (fewer if too few spaces have
    two or more binds)."""
    held = np.zeros(len(bind_space), dtype=bool)
    left = np.bincount(bind_space)
    want, n = round(fraction * len(bind_space)), 0
    for i in rng.permutation(len(bind_space)):
        if n >= want:
            break
        if left[bind_space[i]] > 1:
            held[i] = True
            left[bind_space[i]] -= 1
            n += 1
    return held


def _bind_columns(uji: UJIData, max_binds: int | None, seed: int) -> tuple[np.ndarray, ...]:
    """Per scan: bind id, space key, RSSI, position, building, floor, user and phone; with
    ``max_binds`` only the scans of that many random binds (ids renumbered)."""
    bind_of = uji.bind_ids()
    cols: tuple[np.ndarray, ...] = (uji.space_keys(), uji.rssi, np.c_[uji.x, uji.y])
    cols += (uji.building, uji.floor, uji.user, uji.phone)
    if max_binds is not None and max_binds < bind_of.max() + 1:
        keep = np.random.default_rng(seed).choice(bind_of.max() + 1, max_binds, replace=False)
        rows = np.isin(bind_of, keep)
        cols = tuple(x[rows] for x in cols)
        bind_of = np.unique(bind_of[rows], return_inverse=True)[1].ravel()
    return (bind_of, *cols)


def organic_binds(
    uji: UJIData,
    max_binds: int | None = None,
    seed: int = 0,
    held_out: str = "binds",
    held_out_fraction: float = 0.15,
) -> OrganicBinds:
    """UJIIndoorLoc scans (:func:`oil.eval.uji.load_uji`) → :class:`OrganicBinds`: a bind
    per (building, floor, space, relative position, user, phone) (:meth:`UJIData.bind_ids`).

    Parameters
    ----------
    uji : UJIData
    max_binds : int, optional
        Keep a random subset of binds (for quick runs and tests).
    seed : int, default 0
    held_out : {"binds", "whole"}, default "binds"
        Where the Fig. 3-8 test scans come from: ``"binds"``, the odd-ranked scans of every
        bind (its own bind is in its space's fingerprint); ``"whole"``, all scans of
        ``held_out_fraction`` of the binds, drawn with ``seed`` (never a space's last bind),
        which are then not in the stream (stream binds are the same either way).
    held_out_fraction : float, default 0.15

    Returns
    -------
    OrganicBinds

    Examples
    --------
    >>> data = organic_binds(UJIData.example_pairs())  # four binds of two scans each
    >>> data.n_binds, len(data.train_rssi), len(data.test_rssi), data.train_bind.tolist()
    (4, 4, 4, [0, 1, 2, 3])
    """
    if held_out not in HELD_OUT:
        raise ValueError(f"held_out must be one of {HELD_OUT}, got {held_out!r}")
    if not 0.0 < held_out_fraction < 1.0:
        raise ValueError(f"held_out_fraction must be in (0, 1), got {held_out_fraction}")
    bind_of, keys, rssi, xy, b, fl, user, phone = _bind_columns(uji, max_binds, seed)
    # alternate scans of each bind: even ranks train (bind vector), odd ranks held out
    order = np.argsort(bind_of, kind="stable")
    starts = np.searchsorted(bind_of[order], bind_of[order])
    rank = np.empty_like(bind_of)
    rank[order] = np.arange(len(order)) - starts
    first = np.unique(bind_of, return_index=True)[1]
    names, space_of_row = np.unique(keys, return_inverse=True)
    space_of_row = space_of_row.ravel()
    if held_out == "binds":
        held = np.zeros(len(first), dtype=bool)
        train, test = rank % 2 == 0, rank % 2 == 1
    else:
        held = _whole_binds_held_out(
            space_of_row[first], held_out_fraction, np.random.default_rng([seed, 2])
        )
        test = held[bind_of]
        train = ~test & (rank % 2 == 0)
    stream = np.flatnonzero(~held)
    new_id = np.full(len(first), -1)
    new_id[stream] = np.arange(len(stream))
    _, vecs = bind_vectors(rssi[train], new_id[bind_of[train]])
    n_sp = len(names)
    sxy = np.zeros((n_sp, 2))
    np.add.at(sxy, space_of_row, xy)
    sxy /= np.bincount(space_of_row, minlength=n_sp)[:, None]
    srow = np.unique(space_of_row, return_index=True)[1]
    return OrganicBinds(
        vectors=vecs,
        space=space_of_row[first[stream]],
        user=user[first[stream]],
        device=phone[first[stream]],
        space_names=tuple(str(x) for x in names),
        space_xy=sxy,
        space_floor=b[srow] * 100 + fl[srow],
        space_group=b[srow],
        train_rssi=rssi[train],
        train_bind=new_id[bind_of[train]],
        test_rssi=rssi[test],
        test_space=space_of_row[test],
        ap_ids=tuple(uji.ap_ids),
    )


def load_uji_binds(
    path: str | Path,
    max_binds: int | None = None,
    seed: int = 0,
    held_out: str = "binds",
    held_out_fraction: float = 0.15,
) -> OrganicBinds:
    """:func:`organic_binds` of a UJIIndoorLoc-format file.

    Parameters
    ----------
    path : str or Path
        A ``trainingData.csv(.gz)``-format file.
    max_binds, seed, held_out, held_out_fraction
        As :func:`organic_binds`.

    Returns
    -------
    OrganicBinds

    Examples
    --------
    >>> import tempfile
    >>> head = "WAP001,WAP002,LONGITUDE,LATITUDE,FLOOR,BUILDINGID,SPACEID,"
    >>> head += "RELATIVEPOSITION,USERID,PHONEID,TIMESTAMP"
    >>> rows = ["-50,100,0,0,0,0,1,1,1,7,10", "-85,-45,10,0,0,0,2,1,2,8,20"]
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = Path(tmp, "scans.csv")
    ...     _ = path.write_text("\\n".join([head, *rows]) + "\\n")
    ...     data = load_uji_binds(path)
    >>> data.n_binds, data.space_names, data.vectors.tolist()
    (2, ('0/0/1/1', '0/0/2/1'), [[-50.0, -100.0], [-85.0, -45.0]])
    """
    return organic_binds(
        load_uji(path),
        max_binds=max_binds,
        seed=seed,
        held_out=held_out,
        held_out_fraction=held_out_fraction,
    )


# ---------------------------------------------------------------------------------------
# The organic stream
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Stream:
    """An organic stream of binds (:func:`make_stream`).

    Parameters
    ----------
    order : ndarray of int
        Bind indices in arrival order.
    claimed : ndarray of int
        The space each bind claims (indexed like the binds).
    erroneous : ndarray of bool
        Whether the claim is wrong.

    Examples
    --------
    >>> s = Stream(np.array([1, 0]), np.array([0, 0]), np.array([False, True]))
    >>> int(s.erroneous.sum())
    1
    """

    order: np.ndarray  # bind indices in arrival order
    claimed: np.ndarray  # claimed space per bind (indexed like binds)
    erroneous: np.ndarray  # bool per bind


def make_stream(
    data: OrganicBinds, p_error: float, error_model: str, rng: np.random.Generator
) -> Stream:
    """Random arrival order; with probability ``p_error`` a bind's space is replaced by a
    different space of the same building (``"building"``) or floor (``"floor"``).

    Parameters
    ----------
    data : OrganicBinds
    p_error : float
        In [0, 1].
    error_model : {"building", "floor"}
    rng : numpy.random.Generator

    Returns
    -------
    Stream

    Examples
    --------
    >>> uji = UJIData.example()  # four scans, four binds (one per user and phone)
    >>> data = organic_binds(uji)
    >>> st = make_stream(data, 1.0, "building", np.random.default_rng(0))
    >>> st.claimed.tolist(), st.erroneous.tolist()  # every bind claims the other space
    ([1, 1, 0, 0], [True, True, True, True])
    """
    if error_model not in ERROR_MODELS:
        raise ValueError(f"error_model must be one of {ERROR_MODELS}, got {error_model!r}")
    if not 0.0 <= p_error <= 1.0:
        raise ValueError("p_error must be in [0, 1]")
    n = data.n_binds
    order = rng.permutation(n)
    err = rng.random(n) < p_error
    claimed = data.space.copy()
    key = data.space_group if error_model == "building" else data.space_floor
    for i in np.flatnonzero(err):
        pool = np.flatnonzero((key == key[data.space[i]]) & (np.arange(len(key)) != data.space[i]))
        if len(pool) == 0:
            err[i] = False
            continue
        claimed[i] = rng.choice(pool)
    return Stream(order, claimed, err)


def precision_recall(rejected: np.ndarray, erroneous: np.ndarray) -> tuple[float, float]:
    """Positive = erroneous bind rejected. NaN precision when nothing is rejected.

    Parameters
    ----------
    rejected, erroneous : ndarray of bool
        One per bind.

    Returns
    -------
    precision, recall : float

    Examples
    --------
    >>> p, r = precision_recall(np.array([True, False, True]), np.array([True, True, False]))
    >>> float(p), float(r)
    (0.5, 0.5)
    """
    tp = float((rejected & erroneous).sum())
    p = tp / rejected.sum() if rejected.any() else float("nan")
    r = tp / erroneous.sum() if erroneous.any() else float("nan")
    return p, r


def space_neighbours(data: OrganicBinds, radius: float) -> dict[str, tuple[str, ...]]:
    """The spaces within ``radius`` (m) of each space's centroid on its floor.

    Parameters
    ----------
    data : OrganicBinds
    radius : float

    Returns
    -------
    dict of space name to tuple of space names
        Nearest first.

    Examples
    --------
    >>> uji = UJIData.example()  # four scans, four binds (one per user and phone)
    >>> data = organic_binds(uji)
    >>> space_neighbours(data, 20.0)
    {'0/0/1/1': ('0/0/2/1',), '0/0/2/1': ('0/0/1/1',)}
    >>> space_neighbours(data, 5.0)["0/0/1/1"]
    ()
    """
    names = data.space_names
    cents = {s: tuple(data.space_xy[i]) for i, s in enumerate(names)}
    floors = {s: int(data.space_floor[i]) for i, s in enumerate(names)}
    return neighbour_graph(cents, floors, radius)


def run_filter_stream(
    data: OrganicBinds,
    stream: Stream,
    bind_filter: BindFilter | None,
    neighbours: dict[str, tuple[str, ...]] | None = None,
    n_checkpoints: int = 20,
    reexamine: str = "changed",
    final_reclassify: bool = False,
    progress: Callable[[Iterable[Any]], Iterable[Any]] | None = None,
) -> dict[str, Any]:
    """Replay the stream through a :class:`BindStore`; returns final statuses and the
    precision/recall curve over rounds. ``bind_filter=None`` accepts everything.

    Parameters
    ----------
    data : OrganicBinds
    stream : Stream
    bind_filter : BindFilter or None
    neighbours : dict, optional
        Defaults to :func:`space_neighbours` at the filter's radius.
    n_checkpoints : int, default 20
        Points of the curve.
    reexamine : {"changed", "always"}, default "changed"
    final_reclassify : bool, default False
        Re-run the filter over every space once the stream is in.
    progress : callable, optional
        Wraps the stream's iteration (e.g. ``tqdm``).

    Returns
    -------
    dict
        ``accepted`` (bool per bind) and ``curve`` (round, precision, recall, ...).

    Examples
    --------
    >>> uji = UJIData.example_pairs()  # four binds of two scans each (one held out)
    >>> data = organic_binds(uji)
    >>> st = make_stream(data, 1.0, "building", np.random.default_rng(0))
    >>> res = run_filter_stream(data, st, BindFilter(), n_checkpoints=2)
    >>> res["accepted"].tolist(), [c["round"] for c in res["curve"]]
    ([True, True, True, True], [1, 4])
    """
    names = data.space_names
    accepted = np.ones(data.n_binds, dtype=bool)
    curve: list[dict[str, Any]] = []
    if bind_filter is None:
        return {"accepted": accepted, "curve": curve}
    if neighbours is None:
        neighbours = space_neighbours(data, bind_filter.radius)
    groups = {s: int(data.space_group[i]) for i, s in enumerate(names)}
    store = BindStore(bind_filter, neighbours, data.vectors.shape[1], groups, reexamine)
    checkpoints = set(np.linspace(1, data.n_binds, n_checkpoints).astype(int).tolist())
    it: Iterable[tuple[int, Any]] = enumerate(stream.order, start=1)
    it = progress(it) if progress else it
    for rnd, i in it:
        store.add(
            names[stream.claimed[i]],
            int(i),
            data.vectors[i],
            int(data.user[i]),
            int(data.device[i]),
        )
        if rnd in checkpoints:
            seen = np.array(store.ids)
            rej = ~store.accepted
            p, r = precision_recall(rej, stream.erroneous[seen])
            curve.append({"round": rnd, "precision": p, "recall": r})
    if final_reclassify:
        store.reclassify()
    ids = np.array(store.ids)
    accepted[ids] = store.accepted
    return {"accepted": accepted, "curve": curve, "examined": store.examined}


# ---------------------------------------------------------------------------------------
# Fig. 3-8: localization accuracy from the accepted binds
# ---------------------------------------------------------------------------------------
@overload
def localization_accuracy(
    data: OrganicBinds,
    claimed: np.ndarray,
    keep: np.ndarray,
    test_idx: np.ndarray,
    localizer: str = ...,
    details: Literal[False] = ...,
) -> float: ...


@overload
def localization_accuracy(
    data: OrganicBinds,
    claimed: np.ndarray,
    keep: np.ndarray,
    test_idx: np.ndarray,
    localizer: str = ...,
    *,
    details: Literal[True],
) -> dict[str, float]: ...


def localization_accuracy(
    data: OrganicBinds,
    claimed: np.ndarray,
    keep: np.ndarray,
    test_idx: np.ndarray,
    localizer: str = "thesis",
    details: bool = False,
) -> float | dict[str, float]:
    """Space hit rate of held-out scans ``test_idx`` when fingerprints are built from the
    train scans of the binds in ``keep``, each under its *claimed* space.

    With ``details``: a dict with ``space`` (hit rate), ``floor`` (floor hit rate) and
    ``error_m`` (mean distance between predicted and true space centroids, unknown = miss).

    Uses the localizer of :func:`oil.eval.uji.make_localizer` (``"thesis"``: naive Bayes,
    Eq. 2.4, KDE 4 dB, m-estimate; ``"oil"``: the tuned hierarchical one).

    Parameters
    ----------
    data : OrganicBinds
    claimed : ndarray of int
        The space each bind claims.
    keep : ndarray of bool
        The binds whose scans build the fingerprints.
    test_idx : ndarray of int (rows of ``data.test_rssi``)
    localizer : {"thesis", "oil"}, default "thesis"
    details : bool, default False

    Returns
    -------
    float or dict of str to float

    Examples
    --------
    >>> uji = UJIData.example_pairs()  # four binds of two scans each (one held out)
    >>> data = organic_binds(uji)
    >>> keep = np.ones(data.n_binds, dtype=bool)
    >>> localization_accuracy(data, data.space, keep, np.arange(4), details=True)
    {'space': 1.0, 'floor': 1.0, 'error_m': 0.0}
    """
    from oil.eval.uji import make_localizer
    from oil.fingerprint.database import FingerprintDB

    if not keep.any():
        return {"space": 0.0, "floor": 0.0, "error_m": float("nan")} if details else 0.0
    row_space = claimed[data.train_bind]
    rows = keep[data.train_bind]
    db = FingerprintDB()
    ap_ids = data.ap_ids or tuple(f"ap{j}" for j in range(data.train_rssi.shape[1]))
    order = np.argsort(row_space[rows], kind="stable")
    r_idx = np.flatnonzero(rows)[order]
    sp_sorted = row_space[r_idx]
    cuts = np.flatnonzero(np.diff(sp_sorted)) + 1
    for grp in np.split(r_idx, cuts):
        db.add_matrix(data.space_names[row_space[grp[0]]], data.train_rssi[grp], ap_ids)
    loc = make_localizer(localizer).fit(db)
    ap_col = np.array([loc.ap_index_.get(a, -1) for a in ap_ids])
    index = {s: k for k, s in enumerate(data.space_names)}
    pred = np.full(len(test_idx), -1)
    for n, i in enumerate(test_idx):
        r = data.test_rssi[i]
        h = np.flatnonzero(~np.isnan(r) & (ap_col >= 0))
        if len(h) == 0:
            continue
        res = loc.localize_indexed(ap_col[h], r[h])
        if res.best is not None:
            pred[n] = index[res.best]
    true = data.test_space[test_idx]
    known = pred >= 0
    hit = float((pred == true).mean()) if len(true) else 0.0
    if not details:
        return hit
    err = np.linalg.norm(data.space_xy[pred[known]] - data.space_xy[true[known]], axis=1)
    return {
        "space": hit,
        "floor": float(
            (known & (data.space_floor[np.maximum(pred, 0)] == data.space_floor[true])).mean()
        ),
        "error_m": float(err.mean()) if len(err) else float("nan"),
    }


def _test_subset(data: OrganicBinds, n_test: int | None, rng: np.random.Generator) -> np.ndarray:
    n = len(data.test_rssi)
    if n_test is None or n_test >= n:
        return np.arange(n)
    return np.sort(rng.choice(n, n_test, replace=False))


def relabel_rejected(data: OrganicBinds, claimed: np.ndarray, accepted: np.ndarray) -> np.ndarray:
    """Beyond the thesis: move each rejected bind to the space of its nearest accepted bind
    (Eq. 3.2) in the same building — the contrast method's "best match elsewhere".

    Parameters
    ----------
    data : OrganicBinds
    claimed : ndarray of int
    accepted : ndarray of bool

    Returns
    -------
    ndarray of int
        The claimed spaces, rejected binds moved.

    Examples
    --------
    >>> uji = UJIData.example_pairs()  # four binds of two scans each (one held out)
    >>> data = organic_binds(uji)
    >>> relabel_rejected(data, np.array([0, 1, 1, 1]), np.array([True, False, True, True]))
    array([0, 0, 1, 1])
    """
    from oil.organic.signal_distance import pairwise_signal_distance

    out = claimed.copy()
    rej, acc = np.flatnonzero(~accepted), np.flatnonzero(accepted)
    if len(rej) == 0 or len(acc) == 0:
        return out
    d = pairwise_signal_distance(data.vectors[rej], data.vectors[acc])
    g = data.space_group
    d[g[claimed[rej]][:, None] != g[claimed[acc]][None, :]] = np.inf
    out[rej] = claimed[acc[np.argmin(d, axis=1)]]
    return out


def accuracy_sweep(
    data: OrganicBinds,
    p_errors: Sequence[float],
    error_model: str,
    bind_filter: BindFilter,
    seed: int = 0,
    n_test: int | None = 1000,
    localizer: str = "thesis",
    progress: Callable[[int], object] | None = None,
    relabel: bool = False,
) -> list[dict[str, Any]]:
    """Fig. 3-8: accuracy against p_e for no filter, the clustering/contrast filter and an
    oracle (exactly the erroneous binds removed); with ``relabel`` also the filter with
    rejected binds moved to their best-matching space (:func:`relabel_rejected`).

    Parameters
    ----------
    data : OrganicBinds
    p_errors : sequence of float
    error_model, bind_filter, seed
        As :func:`make_stream` and :func:`run_filter_stream`.
    n_test : int, optional
        Held-out scans localized (a random subset; all with None).
    localizer, progress, relabel
        As :func:`localization_accuracy`; ``progress(1)`` after each p_e.

    Returns
    -------
    list of dict
        One row per p_e: precision, recall, accuracy, floor and error per variant, gains.

    Examples
    --------
    >>> uji = UJIData.example_pairs()  # four binds of two scans each (one held out)
    >>> data = organic_binds(uji)
    >>> row = accuracy_sweep(data, [0.0], "building", BindFilter(), n_test=None)[0]
    >>> row["accuracy_no_filter"], row["accuracy_oracle"], row["gain"]
    (1.0, 1.0, 0.0)
    """
    rng = np.random.default_rng(seed)
    test_idx = _test_subset(data, n_test, rng)
    out = []
    for pe in p_errors:
        st = make_stream(
            data, float(pe), error_model, np.random.default_rng([seed, int(pe * 1000)])
        )
        res = run_filter_stream(data, st, bind_filter)
        p, r = precision_recall(~res["accepted"], st.erroneous)
        row: dict[str, Any] = {"p_error": float(pe), "precision": p, "recall": r}
        for name, keep in (
            ("no_filter", np.ones(data.n_binds, dtype=bool)),
            ("filter", res["accepted"]),
            ("oracle", ~st.erroneous),
        ):
            m = localization_accuracy(data, st.claimed, keep, test_idx, localizer, details=True)
            row[f"accuracy_{name}"] = m["space"]
            row[f"floor_{name}"] = m["floor"]
            row[f"error_m_{name}"] = m["error_m"]
        if relabel:
            moved = relabel_rejected(data, st.claimed, res["accepted"])
            m = localization_accuracy(
                data, moved, np.ones(data.n_binds, dtype=bool), test_idx, localizer, details=True
            )
            row["accuracy_relabel"] = m["space"]
            row["error_m_relabel"] = m["error_m"]
            rej = ~res["accepted"]
            row["relabel_correct"] = (
                float((moved[rej] == data.space[rej]).mean()) if rej.any() else float("nan")
            )
        row["gain"] = row["accuracy_filter"] - row["accuracy_no_filter"]
        row["gain_oracle"] = row["accuracy_oracle"] - row["accuracy_no_filter"]
        out.append(row)
        if progress:
            progress(1)
    return out


# ---------------------------------------------------------------------------------------
# Fig. 3-7 and the full evaluation
# ---------------------------------------------------------------------------------------
def filter_comparison(
    data: OrganicBinds,
    p_error: float,
    error_model: str,
    filters: dict[str, BindFilter],
    seed: int = 0,
    n_checkpoints: int = 20,
    progress: Callable[[int], object] | None = None,
) -> dict[str, dict[str, Any]]:
    """Fig. 3-7: precision/recall over rounds and at the end, for each named filter, on the
    same stream.

    Parameters
    ----------
    data : OrganicBinds
    p_error, error_model, seed
        Of the stream (:func:`make_stream`).
    filters : dict of str to BindFilter
    n_checkpoints : int, default 20
    progress : callable, optional
        Called with 1 after each filter.

    Returns
    -------
    dict of str to dict
        Per filter: its settings, final precision and recall, counts and curve.

    Examples
    --------
    >>> uji = UJIData.example_pairs()  # four binds of two scans each (one held out)
    >>> data = organic_binds(uji)
    >>> out = filter_comparison(data, 0.5, "building", {"thesis": BindFilter()}, n_checkpoints=2)
    >>> out["thesis"]["method"], out["thesis"]["n_erroneous"], out["thesis"]["n_rejected"]
    ('thesis', 2, 0)
    """
    st = make_stream(data, p_error, error_model, np.random.default_rng(seed))
    out = {}
    for name, f in filters.items():
        res = run_filter_stream(data, st, f, n_checkpoints=n_checkpoints)
        p, r = precision_recall(~res["accepted"], st.erroneous)
        out[name] = {
            "method": f.method,
            "d_star": f.d_star,
            "margin": f.margin,
            "radius": f.radius,
            "precision": p,
            "recall": r,
            "n_erroneous": int(st.erroneous.sum()),
            "n_rejected": int((~res["accepted"]).sum()),
            "curve": res["curve"],
        }
        if progress:
            progress(1)
    return out


def _clean(x: Any) -> Any:
    """JSON-safe: NaN → None, numpy scalars → Python."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not np.isfinite(x) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    return x


def plot_results(result: dict[str, Any], out_dir: str | Path) -> list[Path]:
    """PNG plots of Figs. 3-6, 3-7 and 3-8 from a result dict (Agg backend).

    Parameters
    ----------
    result : dict
        Of :func:`oil.eval.organic_study.evaluate_organic`: ``filters`` (Fig. 3-7),
        ``accuracy`` (Fig. 3-8), ``prompting`` (Fig. 3-6), each optional.
    out_dir : str or Path

    Returns
    -------
    list of Path
        The PNGs written.

    Examples
    --------
    >>> import tempfile
    >>> rows = [{"p_error": pe, "accuracy_oracle": 0.9, "accuracy_filter": 0.85,
    ...          "accuracy_no_filter": 0.8 - pe} for pe in (0.0, 0.2)]
    >>> with tempfile.TemporaryDirectory() as d:
    ...     paths = plot_results({"data_name": "toy", "error_model": "building",
    ...                           "accuracy": rows}, d)
    >>> [p.name for p in paths]
    ['fig3-8_toy_building.png']
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    tag = result.get("data_name", "data")
    if "filters" in result:
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for name, v in result["filters"].items():
            rounds = [c["round"] for c in v["curve"]]
            axes[0].plot(rounds, [c["precision"] for c in v["curve"]], label=name)
            axes[1].plot(rounds, [c["recall"] for c in v["curve"]], label=name)
        for ax, t in zip(axes, ("precision", "recall"), strict=True):
            ax.set_xlabel("round (binds received)")
            ax.set_ylabel(t)
            ax.set_ylim(0, 1.02)
            ax.grid(alpha=0.3)
        axes[0].legend()
        fig.suptitle(f"Fig. 3-7 ({tag}, p_e={result['p_error']}, {result['error_model']} model)")
        p = out_dir / f"fig3-7_{tag}_{result['error_model']}.png"
        paths.append(save_figure(fig, p, dpi=110))
    if result.get("accuracy"):
        fig, ax = plt.subplots(figsize=(5.5, 4))
        pe = [r["p_error"] for r in result["accuracy"]]
        for k, lab in (
            ("accuracy_oracle", "oracle"),
            ("accuracy_filter", "filter"),
            ("accuracy_no_filter", "no filter"),
        ):
            ax.plot(pe, [r[k] for r in result["accuracy"]], marker="o", label=lab)
        ax.set_xlabel("fraction of erroneous binds p_e")
        ax.set_ylabel("localization accuracy (space)")
        ax.grid(alpha=0.3)
        ax.legend()
        ax.set_title(f"Fig. 3-8 ({tag}, {result['error_model']} model)")
        p = out_dir / f"fig3-8_{tag}_{result['error_model']}.png"
        paths.append(save_figure(fig, p, dpi=110))
    if result.get("prompting"):
        fig, ax = plt.subplots(figsize=(5.5, 4))
        for pol, v in result["prompting"]["policies"].items():
            ax.plot(v["curve"]["prompts"], v["curve"]["coverage"], label=pol)
        ax.axhline(result["prompting"]["target"], color="grey", lw=0.8, ls="--")
        ax.set_xlabel("number of prompts")
        ax.set_ylabel("coverage")
        ax.grid(alpha=0.3)
        ax.legend()
        size = result["prompting"]["size"]
        ax.set_title(f"Fig. 3-6 ({size}x{size} grid, {result['prompting']['runs']} runs)")
        p = out_dir / "fig3-6_prompting.png"
        paths.append(save_figure(fig, p, dpi=110))
    return paths
