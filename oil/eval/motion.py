"""Motion-classification evaluations (thesis §6.5): HAPT, simulated logs, mall-trace turns.

Data sets become lists of :class:`LabelledLog` (a log, its per-frame labels, a group
such as the person, and its feature table, computed once). On top: training, scoring
(:func:`oil.motion.metrics.report`), leave-people-out k-fold, the feature-window ablation
of Figure 6-5 (by selecting window columns of the same tables), and turn detection on
the mall traces with turn truth derived from the rotation vector and the waypoint path.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from oil.files import write_figure
from oil.motion.features import FeatureConfig, FeatureTable, extract, labels_at
from oil.motion.labeller import MotionLabeller
from oil.motion.labels import UNLABELLED, Motion, intervals_at, read_intervals
from oil.motion.metrics import report
from oil.motion.preprocess import lowpass
from oil.motion.readers import ilc_trace_files, read_hapt, read_ilc_trace
from oil.motion.sensor_log import SensorLog, SensorLogError, read_csv


@dataclass
class LabelledLog:
    """A sensor log with its per-frame labels and, once computed, its feature table.

    Parameters
    ----------
    name : str
    group : str
        What folds split by (the person, the floor...).
    log : SensorLog
    labels : ndarray of object
        One motion label (``"Walking,Straight,Flat"``...) per frame.
    table : FeatureTable, optional
        :func:`with_features` computes it.
    extra : dict
        E.g. the true ``turns`` of a mall trace.

    Examples
    --------
    >>> items = sim_items(2, seed=0, duration_s=20.0)  # two short simulated logs
    >>> items[0].name, items[0].group, items[0].labels[0]
    ('sim-0-000', '0-0', 'Standing,Straight,Flat')
    >>> items[0].features
    Traceback (most recent call last):
    ...
    ValueError: sim-0-000: no feature table (call with_features first)
    """

    name: str
    group: str
    log: SensorLog
    labels: np.ndarray  # per frame
    table: FeatureTable | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def features(self) -> FeatureTable:
        """The feature table (:func:`with_features` computes it)."""
        if self.table is None:
            raise ValueError(f"{self.name}: no feature table (call with_features first)")
        return self.table


def parse_ids(text: str | None) -> set[int] | None:
    """``"1-18,20"`` → {1..18, 20}; ``None``/empty → ``None`` (all).

    Parameters
    ----------
    text : str or None

    Returns
    -------
    set of int or None

    Examples
    --------
    >>> sorted(parse_ids("1-3,7")), parse_ids("")
    ([1, 2, 3, 7], None)
    """
    if not text:
        return None
    out: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)\s*-\s*(\d+)", part)
        if m:
            out.update(range(int(m[1]), int(m[2]) + 1))
        elif part.isdigit():
            out.add(int(part))
        else:
            raise ValueError(f"cannot parse id list {text!r} (use e.g. 1-18,20)")
    return out


def with_features(
    items: list[LabelledLog],
    cfg: FeatureConfig | None = None,
    progress: Callable[[Iterable[Any]], Iterable[Any]] | None = None,
) -> list[LabelledLog]:
    """Compute (once) each item's feature table.

    Parameters
    ----------
    items : list of LabelledLog
    cfg : FeatureConfig, optional
    progress : callable, optional
        Wraps the iteration (e.g. ``tqdm``).

    Returns
    -------
    list of LabelledLog
        ``items``, each with its table.

    Examples
    --------
    >>> items = sim_items(2, seed=0, duration_s=20.0)  # two short simulated logs
    >>> table = with_features(items)[0].features
    >>> table.values.shape[0] == len(items[0].labels), table.names[0]
    (True, 'acc_range@1')
    """
    it = progress(items) if progress else items
    for item in it:
        if item.table is None:
            item.table = extract(item.log, cfg)
    return items


def hapt_items(
    path: str | Path, people: set[int] | None = None, frame_s: float = 1 / 3
) -> list[LabelledLog]:
    """The recordings of a HAPT-layout ``.npz`` file, labelled per frame.

    Parameters
    ----------
    path : str or Path
        The ``.npz`` file (``acc`` in g, ``gyro``, ``label``, ``user``, ``start``,
        ``rate_hz``).
    people : set of int, optional
        Only these users' recordings.
    frame_s : float
        Frame length, seconds.

    Returns
    -------
    list of LabelledLog
        One per recording, grouped by user.

    Examples
    --------
    >>> import tempfile
    >>> f = Path(tempfile.mkdtemp()) / "hapt.npz"
    >>> np.savez(f, acc=np.tile([0.0, 0.0, 1.0], (500, 1)), gyro=np.zeros((500, 3)),
    ...          label=np.ones(500, int), user=np.array([3]), start=np.array([0, 500]),
    ...          rate_hz=50.0)  # 10 s of HAPT activity 1, walking, by user 3
    >>> [(i.name, i.group, len(i.labels), i.labels[0]) for i in hapt_items(f)]
    [('hapt-00', '3', 29, 'Walking,Straight,Flat')]
    >>> hapt_items(f, people={4})
    []
    """
    out = []
    for r in read_hapt(path, people):
        from oil.motion.features import frame_centres

        ft = frame_centres(r.log, frame_s)
        out.append(
            LabelledLog(r.name, str(r.person), r.log, labels_at(r.log.acc.t, r.sample_labels, ft))
        )
    return out


def sim_items(
    n: int, seed: int = 0, duration_s: float = 180.0, frame_s: float = 1 / 3
) -> list[LabelledLog]:
    """``n`` logs of the IMU simulator (:func:`oil.sim.imu.simulate_many`), labelled per
    frame from the simulator's truth.

    Parameters
    ----------
    n : int
    seed : int, default 0
    duration_s : float, default 180.0
    frame_s : float, default 1/3
        Frame length, seconds (thesis §6.3).

    Returns
    -------
    list of LabelledLog

    Examples
    --------
    >>> items = sim_items(2, seed=0, duration_s=20.0)  # two short simulated logs
    >>> [(i.name, len(i.labels)) for i in items]
    [('sim-0-000', 100), ('sim-0-001', 112)]
    """
    from oil.motion.features import frame_centres
    from oil.sim.imu import simulate_many

    out = []
    for i, r in enumerate(simulate_many(n, seed, duration_s)):
        ft = frame_centres(r.log, frame_s)
        out.append(
            LabelledLog(
                f"sim-{seed}-{i:03d}",
                f"{seed}-{i}",
                r.log,
                labels_at(r.sample_t, r.sample_labels, ft),
            )
        )
    return out


def csv_items(directory: str | Path, frame_s: float = 1 / 3) -> list[LabelledLog]:
    """OIL CSV logs ``X.csv`` with label files ``X.labels.csv`` (as ``oil sim imu`` writes).

    Parameters
    ----------
    directory : str or Path
        The folder of the logs.
    frame_s : float
        Frame length, seconds.

    Returns
    -------
    list of LabelledLog
        One per log, sorted by name; frames unlabelled without a label file.

    Examples
    --------
    >>> import tempfile
    >>> from oil.motion.labels import write_intervals
    >>> from oil.motion.sensor_log import SensorLog, Stream, write_csv
    >>> d, t = Path(tempfile.mkdtemp()), np.arange(0, 10, 0.02)
    >>> write_csv(SensorLog(Stream(t, np.tile([0.0, 0.0, 9.81], (len(t), 1)))), d / "a.csv")
    >>> write_intervals([(0.0, 10.0, "Standing,Straight,Flat")], d / "a.labels.csv")
    >>> [(i.name, len(i.labels), i.labels[0]) for i in csv_items(d)]
    [('a', 29, 'Standing,Straight,Flat')]
    """
    from oil.motion.features import frame_centres

    out = []
    for f in sorted(Path(directory).glob("*.csv")):
        if f.name.endswith(".labels.csv"):
            continue
        lab = f.with_name(f.name[:-4] + ".labels.csv")
        log = read_csv(f)
        ft = frame_centres(log, frame_s)
        labels = (
            intervals_at(read_intervals(lab), ft)
            if lab.exists()
            else np.full(len(ft), UNLABELLED, dtype=object)
        )
        out.append(LabelledLog(f.stem, f.stem, log, labels))
    return out


# ---------------------------------------------------------------------------------------
# mall traces: turn truth from the rotation vector and the waypoint path


@dataclass(frozen=True)
class TurnEvent:
    """One turn of a walker in a mall trace (:func:`ilc_turns`).

    Parameters
    ----------
    start_s, end_s : float
        Seconds into the log.
    angle_deg : float
        Net heading change, + left.
    path_angle_deg : float or None
        Course change of the waypoint path around it.

    Examples
    --------
    >>> TurnEvent(3.0, 4.5, -88.0, -90.0).direction
    'Right'
    """

    start_s: float
    end_s: float
    angle_deg: float  # + left, - right
    path_angle_deg: float | None  # course change of the waypoint path around it

    @property
    def direction(self) -> str:
        """``"Left"`` or ``"Right"``."""
        return "Left" if self.angle_deg > 0 else "Right"


def rotvec_heading(log: SensorLog) -> tuple[np.ndarray, np.ndarray]:
    """Heading (rad, unwrapped, + = left/CCW) of the device y axis from the rotation vector.

    Parameters
    ----------
    log : SensorLog
        A log with a ``rotvec`` extra stream (unit quaternions x, y, z, w).

    Returns
    -------
    t, heading : array
        The rotation vector's times and the heading there.

    Examples
    --------
    >>> from oil.motion.sensor_log import SensorLog, Stream
    >>> t = np.arange(0, 10, 0.02)  # 50 Hz; a 90 degree left turn from 4 s to 5 s
    >>> yaw = np.radians(90.0) * np.clip(t - 4.0, 0.0, 1.0)
    >>> q = np.c_[np.zeros((len(t), 2)), np.sin(yaw / 2), np.cos(yaw / 2)]
    >>> bounce = np.where(t < 7, 2.0 * np.sin(4 * np.pi * t), 0.0)  # steps until 7 s
    >>> acc = np.c_[np.zeros((len(t), 2)), 9.81 + bounce]
    >>> log = SensorLog(Stream(t, acc), extras={"rotvec": Stream(t, q)})
    >>> ht, h = rotvec_heading(log)
    >>> (np.degrees(h[[0, 250, -1]]).round(1) + 0.0).tolist()  # at 0 s, 5 s and the end
    [0.0, 90.0, 90.0]
    """
    rv = log.extras["rotvec"]
    x, y, z, w = rv.values[:, 0], rv.values[:, 1], rv.values[:, 2], rv.values[:, 3]
    # second column of the device→world rotation matrix (image of device y)
    fe = 2 * (x * y - z * w)
    fn = 1 - 2 * (x * x + z * z)
    return rv.t, np.unwrap(np.arctan2(-fe, fn))


def _course(wp_t: np.ndarray, wp_xy: np.ndarray, t: float, before: bool) -> float | None:
    """Course (rad, CCW from +y) of the waypoint leg just before/after time ``t``."""
    k = int(np.searchsorted(wp_t, t))
    if before:
        i, j = k - 2, k - 1
        if i < 0:
            i, j = k - 1, k
    else:
        i, j = k, k + 1
        if j >= len(wp_t):
            i, j = k - 1, k
    if i < 0 or j >= len(wp_t) or i == j:
        return None
    d = wp_xy[j] - wp_xy[i]
    if np.hypot(*d) < 0.5:
        return None
    return float(np.arctan2(-d[0], d[1]))


def ilc_turns(
    log: SensorLog, rate_thr_deg: float = 20.0, min_angle_deg: float = 45.0, gap_s: float = 0.6
) -> list[TurnEvent]:
    """Turns of the walker: bursts of heading change of the (flat-held) phone.

    The rotation-vector heading is low-passed (1 Hz, zero phase); runs with
    ``|rate| > rate_thr_deg`` °/s, merged across gaps under ``gap_s``, whose net heading
    change exceeds ``min_angle_deg`` are turns. The waypoint path's course change around
    each turn is attached for agreement checks.

    Parameters
    ----------
    log : SensorLog
        A mall trace (``rotvec``, optionally ``waypoint`` extras).
    rate_thr_deg, min_angle_deg, gap_s : float
        The rate threshold (°/s), the least net turn (°) and the longest gap bridged (s).

    Returns
    -------
    list of TurnEvent
        In time order (empty without a rotation vector).

    Examples
    --------
    >>> from oil.motion.sensor_log import SensorLog, Stream
    >>> t = np.arange(0, 10, 0.02)  # 50 Hz; a 90 degree left turn from 4 s to 5 s
    >>> yaw = np.radians(90.0) * np.clip(t - 4.0, 0.0, 1.0)
    >>> q = np.c_[np.zeros((len(t), 2)), np.sin(yaw / 2), np.cos(yaw / 2)]
    >>> bounce = np.where(t < 7, 2.0 * np.sin(4 * np.pi * t), 0.0)  # steps until 7 s
    >>> acc = np.c_[np.zeros((len(t), 2)), 9.81 + bounce]
    >>> log = SensorLog(Stream(t, acc), extras={"rotvec": Stream(t, q)})
    >>> [(e.direction, round(e.start_s, 1), round(e.end_s, 1), round(e.angle_deg))
    ...  for e in ilc_turns(log)]
    [('Left', 3.9, 5.1, 89)]
    """
    if "rotvec" not in log.extras:
        return []
    t, h = rotvec_heading(log)
    rate = 1.0 / np.median(np.diff(t))
    hs = lowpass(h, rate, 1.0, 3, zero_phase=True)
    r = np.degrees(np.gradient(hs, t))
    fast = np.abs(r) > rate_thr_deg
    runs = _runs(fast)
    merged: list[list[int]] = []
    for a, b in runs:
        same = merged and np.sign(r[a]) == np.sign(r[merged[-1][1] - 1])
        if same and t[a] - t[merged[-1][1] - 1] < gap_s:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    wp = log.extras.get("waypoint")
    out = []
    for a, b in merged:
        ang = float(np.degrees(hs[b - 1] - hs[a]))
        if abs(ang) < min_angle_deg:
            continue
        path = None
        if wp is not None and len(wp.t) >= 2:
            c0 = _course(wp.t, wp.values, float(t[a]), True)
            c1 = _course(wp.t, wp.values, float(t[b - 1]), False)
            if c0 is not None and c1 is not None:
                path = float(np.degrees(np.angle(np.exp(1j * (c1 - c0)))))
        out.append(TurnEvent(float(t[a]), float(t[b - 1]), ang, path))
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def ilc_frame_labels(
    log: SensorLog, frame_t: np.ndarray, turns: list[TurnEvent], still_std: float = 0.4
) -> np.ndarray:
    """Per-frame labels for a mall trace: Walking/Standing × Straight/turns, Flat.

    Parameters
    ----------
    log : SensorLog
        The trace.
    frame_t : array
        Frame centres (s).
    turns : list of TurnEvent
        The trace's turns (:func:`ilc_turns`).
    still_std : float
        Below this standard deviation (m/s^2) of the acceleration over 2 s: standing.

    Returns
    -------
    array of str
        One motion label per frame.

    Examples
    --------
    >>> from oil.motion.sensor_log import SensorLog, Stream
    >>> t = np.arange(0, 10, 0.02)  # 50 Hz; a 90 degree left turn from 4 s to 5 s
    >>> yaw = np.radians(90.0) * np.clip(t - 4.0, 0.0, 1.0)
    >>> q = np.c_[np.zeros((len(t), 2)), np.sin(yaw / 2), np.cos(yaw / 2)]
    >>> bounce = np.where(t < 7, 2.0 * np.sin(4 * np.pi * t), 0.0)  # steps until 7 s
    >>> acc = np.c_[np.zeros((len(t), 2)), 9.81 + bounce]
    >>> log = SensorLog(Stream(t, acc), extras={"rotvec": Stream(t, q)})
    >>> ilc_frame_labels(log, np.array([2.0, 4.5, 8.5]), ilc_turns(log)).tolist()
    ['Walking,Straight,Flat', 'Walking,LeftTurn,Flat', 'Standing,Straight,Flat']
    """
    a = np.linalg.norm(log.acc.values, axis=1)
    W = max(2, int(2 * log.acc.rate_hz))
    c1 = np.concatenate([[0], np.cumsum(a)])
    c2 = np.concatenate([[0], np.cumsum(a * a)])
    idx = np.clip(np.searchsorted(log.acc.t, frame_t) - W // 2, 0, max(len(a) - W, 0))
    m = (c1[idx + W] - c1[idx]) / W
    sd = np.sqrt(np.maximum((c2[idx + W] - c2[idx]) / W - m * m, 0))
    principal = np.where(sd < still_std, "Standing", "Walking")
    lateral = np.full(len(frame_t), "Straight", dtype=object)
    for ev in turns:
        kind = "UTurn" if abs(ev.angle_deg) > 135 else "Turn"
        sel = (frame_t >= ev.start_s) & (frame_t <= ev.end_s)
        lateral[sel] = ev.direction + kind
    return np.array(
        [f"{p},{lat},Flat" for p, lat in zip(principal, lateral, strict=True)], dtype=object
    )


def ilc_items(
    site_dir: str | Path,
    floors: set[str] | None = None,
    frame_s: float = 1 / 3,
    skipped: list[tuple[Path, str]] | None = None,
) -> list[LabelledLog]:
    """The mall traces of an ILC site, labelled per frame (:func:`ilc_frame_labels`).

    Parameters
    ----------
    site_dir : str or Path
        The site (``<floor>/traces/*.txt[.gz]``).
    floors : set of str, optional
        Only these floors.
    frame_s : float
        Frame length, seconds.
    skipped : list, optional
        Appended with (file, reason) of each unreadable trace.

    Returns
    -------
    list of LabelledLog
        Traces of at least 6 s, grouped by floor, their turns in ``extra["turns"]``.

    Examples
    --------
    >>> import tempfile
    >>> site, t = Path(tempfile.mkdtemp()), np.arange(0, 10, 0.02)
    >>> (site / "F1" / "traces").mkdir(parents=True)
    >>> z = np.sin(np.radians(45.0) * np.clip(t - 4.0, 0.0, 1.0))  # a left turn at 4-5 s
    >>> a = 9.81 + 2 * np.sin(4 * np.pi * t)  # walking
    >>> lines = [f"{int(1000 * s)}\\tTYPE_ACCELEROMETER\\t0\\t0\\t{v}" for s, v in zip(t, a)]
    >>> lines += [f"{int(1000 * s)}\\tTYPE_ROTATION_VECTOR\\t0\\t0\\t{v}" for s, v in zip(t, z)]
    >>> _ = (site / "F1" / "traces" / "w1.txt").write_text("\\n".join(lines) + "\\n")
    >>> _ = (site / "F1" / "traces" / "empty.txt").write_text("")
    >>> skipped = []
    >>> [(i.name, i.group, [round(e.angle_deg) for e in i.extra["turns"]])
    ...  for i in ilc_items(site, skipped=skipped)], [f.name for f, _ in skipped]
    ([('w1', 'F1', [89])], ['empty.txt'])
    """
    from oil.motion.features import frame_centres

    out = []
    files = [
        f for f in ilc_trace_files(site_dir) if floors is None or f.parent.parent.name in floors
    ]
    for f in files:
        try:
            log = read_ilc_trace(f)
        except (SensorLogError, OSError, EOFError) as e:
            if skipped is not None:
                skipped.append((f, str(e)))
            continue
        floor = f.parent.parent.name
        if log.duration < 6:
            continue
        ft = frame_centres(log, frame_s)
        turns = ilc_turns(log)
        out.append(
            LabelledLog(
                f.name.split(".")[0],
                floor,
                log,
                ilc_frame_labels(log, ft, turns),
                extra={"turns": turns},
            )
        )
    return out


# ---------------------------------------------------------------------------------------
# training and scoring


def train(items: list[LabelledLog], **params: Any) -> MotionLabeller:
    """A :class:`~oil.motion.labeller.MotionLabeller` fitted on ``items``.

    Parameters
    ----------
    items : list of LabelledLog
    **params
        Of the labeller (``c1``, ``c2``, ``max_iterations``, ``feature_config``...).

    Returns
    -------
    MotionLabeller

    Examples
    --------
    >>> items = sim_items(2, seed=0, duration_s=20.0)  # two short simulated logs
    >>> model = train(items[:1], max_iterations=20)
    >>> len(model.feature_names_)
    180
    """
    cfg = params.pop("feature_config", None)
    model = MotionLabeller(feature_config=cfg, **params)
    with_features(items, model._cfg)
    return model.fit([i.log for i in items], [i.labels for i in items], [i.features for i in items])


def predict_items(model: MotionLabeller, items: list[LabelledLog]) -> list[np.ndarray]:
    """Per item, the predicted label of every frame (the model's feature columns).

    Parameters
    ----------
    model : MotionLabeller
    items : list of LabelledLog

    Returns
    -------
    list of ndarray of object

    Examples
    --------
    >>> items = sim_items(2, seed=0, duration_s=20.0)  # two short simulated logs
    >>> pred = predict_items(train(items[:1], max_iterations=20), items[1:])
    >>> len(pred[0]) == len(items[1].labels)
    True
    """
    with_features(items, model._cfg)
    return [model.predict_table(_select(i.features, model.feature_names_)) for i in items]


def _select(table: FeatureTable, names: tuple[str, ...]) -> FeatureTable:
    if table.names == tuple(names):
        return table
    idx = {n: j for j, n in enumerate(table.names)}
    cols = [idx[n] for n in names if n in idx]
    return FeatureTable(
        tuple(table.names[j] for j in cols),
        tuple(table.kinds[j] for j in cols),
        table.values[:, cols],
        table.frame_t,
    )


def evaluate(model: MotionLabeller, items: list[LabelledLog], tolerance: int = 2) -> dict[str, Any]:
    """Scores over all items' labelled frames (see :func:`oil.motion.metrics.report`).

    Parameters
    ----------
    model : MotionLabeller
    items : list of LabelledLog
    tolerance : int, default 2
        Frames of the ±k compensation of §6.5.1.

    Returns
    -------
    dict
        The report (``f_compensated``, ``f_uncompensated``, ``confusion``...) and ``n_logs``.

    Examples
    --------
    >>> items = sim_items(2, seed=0, duration_s=20.0)  # two short simulated logs
    >>> rep = evaluate(train(items[:1], max_iterations=20), items[1:])
    >>> rep["n_logs"], 0.0 <= rep["f_uncompensated"] <= rep["f_compensated"] <= 1.0
    (1, True)
    """
    preds = predict_items(model, items)
    true = np.concatenate([i.labels for i in items]) if items else np.array([], dtype=object)
    pred = np.concatenate(preds) if preds else np.array([], dtype=object)
    out = report(true, pred, tolerance)
    out["n_logs"] = len(items)
    return out


def window_columns(table: FeatureTable, mode: str) -> tuple[str, ...]:
    """Columns for the Figure 6-5 ablation: ``short`` (each feature's smallest window),
    ``long`` (its largest) or ``all``.

    Parameters
    ----------
    table : FeatureTable
        Columns named ``{feature}@{window}``.
    mode : {"short", "long", "all"}

    Returns
    -------
    tuple of str

    Examples
    --------
    >>> items = sim_items(2, seed=0, duration_s=20.0)  # two short simulated logs
    >>> table = with_features(items)[0].features
    >>> short = window_columns(table, "short")
    >>> short[0], len(short), len(window_columns(table, "all"))
    ('acc_range@1', 42, 180)
    """
    if mode == "all":
        return table.names
    by_base: dict[str, list[tuple[int, str]]] = {}
    for n in table.names:
        base, tau = n.rsplit("@", 1)
        by_base.setdefault(base, []).append((int(tau), n))
    pick = min if mode == "short" else max
    if mode not in ("short", "long"):
        raise ValueError("mode must be short, long or all")
    return tuple(pick(v)[1] for v in by_base.values())


def ablation(
    train_items: list[LabelledLog],
    test_items: list[LabelledLog],
    progress: Callable[[Iterable[Any]], Iterable[Any]] | None = None,
    **params: Any,
) -> dict[str, Any]:
    """Figure 6-5: train/test with short-only, long-only and all windows.

    Parameters
    ----------
    train_items, test_items : list of LabelledLog
    progress : callable, optional
        Wraps the iteration over the three modes.
    **params
        Of the labeller.

    Returns
    -------
    dict
        Per mode: F scores, precision, recall, number of columns, F per class.

    Examples
    --------
    >>> items = sim_items(2, seed=0, duration_s=20.0)  # two short simulated logs
    >>> ab = ablation(items[:1], items[1:], max_iterations=10)
    >>> {mode: r["n_columns"] for mode, r in ab.items()}
    {'short': 42, 'long': 42, 'all': 180}
    """
    cfg = params.pop("feature_config", None)
    with_features(train_items + test_items, cfg)
    out: dict[str, Any] = {}
    modes = ("short", "long", "all")
    for mode in progress(modes) if progress else modes:
        cols = window_columns(train_items[0].features, mode)
        model = MotionLabeller(feature_config=cfg, **params)
        model.fit(
            [i.log for i in train_items],
            [i.labels for i in train_items],
            [_select(i.features, cols) for i in train_items],
        )
        r = evaluate(model, test_items)
        out[mode] = {
            "f_compensated": r["f_compensated"],
            "f_uncompensated": r["f_uncompensated"],
            "f_macro": r["f_macro"],
            "precision": r["precision"],
            "recall": r["recall"],
            "n_columns": len(cols),
            "per_class": {c: v["f"] for c, v in r["per_class"].items()},
        }
    return out


def kfold(
    items: list[LabelledLog],
    k: int = 4,
    progress: Callable[[Iterable[Any]], Iterable[Any]] | None = None,
    **params: Any,
) -> dict[str, Any]:
    """Leave-groups-out k-fold: groups (people) sorted and dealt into ``k`` folds.

    Parameters
    ----------
    items : list of LabelledLog
    k : int, default 4
    progress : callable, optional
        Wraps the iteration over folds.
    **params
        Of the labeller.

    Returns
    -------
    dict
        The report over every fold's predictions, and ``folds`` (per fold F scores).

    Examples
    --------
    >>> items = sim_items(2, seed=0, duration_s=20.0)  # two short simulated logs
    >>> out = kfold(items, k=2, max_iterations=10)
    >>> [f["test_groups"] for f in out["folds"]]
    [['0-0'], ['0-1']]
    """
    groups = sorted({i.group for i in items}, key=lambda g: (len(g), g))
    folds = [groups[j::k] for j in range(k)]
    cfg = params.get("feature_config")
    with_features(items, cfg)
    true, pred, per_fold = [], [], []
    for fold in progress(folds) if progress else folds:
        tr = [i for i in items if i.group not in fold]
        te = [i for i in items if i.group in fold]
        model = train(tr, **dict(params))
        p = predict_items(model, te)
        r = report(np.concatenate([i.labels for i in te]), np.concatenate(p))
        per_fold.append(
            {
                "test_groups": fold,
                "f_compensated": r["f_compensated"],
                "f_uncompensated": r["f_uncompensated"],
                "f_macro": r["f_macro"],
            }
        )
        true += [i.labels for i in te]
        pred += p
    out = report(np.concatenate(true), np.concatenate(pred))
    out["folds"] = per_fold
    return out


def turn_detection(
    model: MotionLabeller,
    items: list[LabelledLog],
    slack_s: float = 1.0,
    min_angle_deg: float = 45.0,
) -> dict[str, Any]:
    """Share of true turns over ``min_angle_deg`` detected with the right direction.

    Detected: a predicted turn run of the same side (gaps of 2 frames bridged) overlaps it
    within ``slack_s``; a run overlapping no true heading change of 20° is a false alarm.

    Parameters
    ----------
    model, items, slack_s, min_angle_deg : MotionLabeller, list of LabelledLog, float, float
        The labeller; logs with true turns in ``extra["turns"]``; overlap slack (s); least turn.

    Returns
    -------
    dict
        Turn counts, ``detection_rate``, false alarms (per minute) and path agreement.

    Examples
    --------
    >>> items = sim_items(2, seed=0, duration_s=20.0)  # no true turns: nothing to detect
    >>> turn_detection(train(items[:1], max_iterations=20), items[1:])["n_turns"]
    0
    """
    preds = predict_items(model, items)
    n_true = hit = wrong = 0
    false_alarm = 0
    agree = n_path = 0
    minutes = 0.0
    for item, pred in zip(items, preds, strict=True):
        minutes += item.log.duration / 60
        ft = item.features.frame_t
        lat = [Motion.parse(p).lateral or "Straight" for p in pred]
        side = np.array(
            [1 if x.startswith("Left") else -1 if x.startswith("Right") else 0 for x in lat]
        )
        runs = []
        for sgn in (1, -1):
            m = side == sgn
            for a, b in _runs(m):
                runs.append([sgn, ft[a] - 1 / 6, ft[b - 1] + 1 / 6])
        runs.sort(key=lambda r: r[1])
        bridged: list[list[Any]] = []
        for r in runs:
            if bridged and bridged[-1][0] == r[0] and r[1] - bridged[-1][2] <= 2 / 3 + 1e-9:
                bridged[-1][2] = r[2]
            else:
                bridged.append(r)
        truth = [e for e in item.extra.get("turns", []) if abs(e.angle_deg) >= min_angle_deg]
        weak = ilc_turns(item.log, min_angle_deg=20.0)
        for e in truth:
            n_true += 1
            sgn = 1 if e.angle_deg > 0 else -1
            ov = [r for r in bridged if r[1] <= e.end_s + slack_s and r[2] >= e.start_s - slack_s]
            if any(r[0] == sgn for r in ov):
                hit += 1
            elif ov:
                wrong += 1
            if e.path_angle_deg is not None:
                n_path += 1
                agree += int(np.sign(e.path_angle_deg) == sgn)
        for r in bridged:
            if not any(r[1] <= e.end_s + slack_s and r[2] >= e.start_s - slack_s for e in weak):
                false_alarm += 1
    return {
        "n_turns": n_true,
        "detected_right_direction": hit,
        "wrong_direction": wrong,
        "missed": n_true - hit - wrong,
        "detection_rate": hit / n_true if n_true else None,
        "false_alarms": false_alarm,
        "false_alarms_per_min": false_alarm / minutes if minutes else None,
        "truth_path_agreement": agree / n_path if n_path else None,
        "truth_with_path": n_path,
        "minutes": minutes,
        "n_logs": len(items),
    }


# ---------------------------------------------------------------------------------------
# plots (matplotlib, Agg)


def plot_confusion(rep: dict[str, Any], path: str | Path, title: str = "") -> None:
    """The confusion matrix of a report as a PNG (rows normalised, counts written).

    Parameters
    ----------
    rep : dict
        Of :func:`evaluate` (``confusion``, ``classes``, F scores).
    path : str or Path
    title : str, optional
        Defaults to the F scores.

    Examples
    --------
    >>> import tempfile
    >>> rep = {"confusion": [[3, 1], [0, 4]], "classes": ["Walking,Straight,Flat", "Standing"],
    ...        "f_compensated": 0.9, "f_uncompensated": 0.87}
    >>> with tempfile.TemporaryDirectory() as d:
    ...     plot_confusion(rep, Path(d) / "cm.png")
    ...     print(sorted(p.name for p in Path(d).iterdir()))
    ['cm.png']
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cm = np.asarray(rep["confusion"], dtype=float)
    classes = rep["classes"]
    norm = cm / np.maximum(cm.sum(axis=1, keepdims=True), 1)
    k = len(classes)
    fig, ax = plt.subplots(figsize=(max(5, 0.45 * k + 3), max(4, 0.45 * k + 2)))
    ax.imshow(norm, cmap="Blues", vmin=0, vmax=1)
    for i in range(k):
        for j in range(k):
            if cm[i, j]:
                ax.text(
                    j,
                    i,
                    str(int(cm[i, j])),
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="white" if norm[i, j] > 0.5 else "black",
                )
    short = [c.replace(",Straight", "").replace(",Flat", "") or c for c in classes]
    ax.set_xticks(range(k), short, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(k), short, fontsize=7)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(
        title or f"F comp. {rep['f_compensated']:.3f}, uncomp. {rep['f_uncompensated']:.3f}"
    )
    fig.tight_layout()
    try:
        write_figure(fig, path, dpi=120)
    finally:
        plt.close(fig)


def plot_ablation(ab: dict[str, Any], path: str | Path) -> None:
    """Figure 6-5 as a PNG: F per class for short-only, long-only and all windows.

    Parameters
    ----------
    ab : dict
        Of :func:`ablation`.
    path : str or Path

    Examples
    --------
    >>> import tempfile
    >>> ab = {m: {"per_class": {"Walking": f, "Standing": f}, "f_compensated": f}
    ...       for m, f in (("short", 0.9), ("long", 0.8), ("all", 0.95))}
    >>> with tempfile.TemporaryDirectory() as d:
    ...     plot_ablation(ab, Path(d) / "ab.png")
    ...     print(sorted(p.name for p in Path(d).iterdir()))
    ['ab.png']
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    classes = list(ab["all"]["per_class"])
    x = np.arange(len(classes))
    fig, ax = plt.subplots(figsize=(max(6, 0.5 * len(classes) + 3), 4))
    for k, mode in enumerate(("short", "long", "all")):
        vals = [ab[mode]["per_class"].get(c, 0.0) for c in classes]
        ax.bar(
            x + (k - 1) * 0.27,
            vals,
            0.27,
            label=f"{mode} only ({ab[mode]['f_compensated']:.3f})"
            if mode != "all"
            else f"all ({ab[mode]['f_compensated']:.3f})",
        )
    short = [c.replace(",Straight", "").replace(",Flat", "") for c in classes]
    ax.set_xticks(x, short, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("compensated F")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8, loc="lower center", ncol=3, framealpha=0.9)
    ax.set_title("Feature windows (cf. thesis Figure 6-5)")
    fig.tight_layout()
    try:
        write_figure(fig, path, dpi=120)
    finally:
        plt.close(fig)
