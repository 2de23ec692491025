"""Readers of real recordings into :class:`~oil.motion.sensor_log.SensorLog`.

- HAPT (``hapt.npz``, see the data README): acceleration in g is converted to m/s²;
  each recording becomes one log, with per-sample motion labels (:mod:`oil.motion.labels`).
- ILC mall traces (``*.txt.gz``): accelerometer, gyroscope and magnetometer (calibrated
  variants), plus the rotation vector and the ground-truth waypoints as extras
  ``rotvec`` (x, y, z[, w]) and ``waypoint`` (x, y metres). Time starts at 0 s.
"""

from __future__ import annotations

import gzip
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oil.motion.labels import hapt_to_motion
from oil.motion.preprocess import GRAVITY
from oil.motion.sensor_log import SensorLog, SensorLogError, Stream


@dataclass(frozen=True)
class Recording:
    """A log with per-sample labels (``""`` = unlabelled) and who recorded it.

    Attributes
    ----------
    log : SensorLog
        The sensor streams.
    sample_labels : numpy.ndarray
        Motion label string of each accelerometer sample.
    person : int
        Id of the person who recorded it.
    name : str
        A name for reports, e.g. ``"hapt-03"``.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 1, 0.02)
    >>> rec = Recording(SensorLog(Stream(t, np.zeros((len(t), 3)))), np.full(len(t), ""), 1, "x")
    >>> rec.person, len(rec.sample_labels)
    (1, 50)
    """

    log: SensorLog
    sample_labels: np.ndarray  # (n_acc,) motion strings on the acc clock
    person: int
    name: str


def read_hapt(path: str | Path, people: set[int] | None = None) -> list[Recording]:
    """All recordings of ``path`` (HAPT layout), optionally only those of ``people``.

    Parameters
    ----------
    path : str or pathlib.Path
        A ``.npz`` with ``acc`` (g) and ``gyro`` (rad/s) samples, HAPT ``label`` ids, and
        per recording its ``user`` and ``start`` offset (one more than recordings), and
        ``rate_hz``.
    people : set of int, optional
        Keep only these people's recordings.

    Returns
    -------
    list of Recording
        One per recording, acceleration in m/s², labels mapped to motion strings.

    Examples
    --------
    >>> import tempfile
    >>> import numpy as np
    >>> path = Path(tempfile.mkdtemp()) / "hapt.npz"  # two recordings, 60 and 40 samples
    >>> np.savez(path, acc=np.tile([0.0, 0.0, 1.0], (100, 1)), gyro=np.zeros((100, 3)),
    ...          label=np.r_[np.full(50, 5), np.full(50, 1)], user=np.array([1, 2]),
    ...          start=np.array([0, 60, 100]), rate_hz=50.0)
    >>> recs = read_hapt(path)
    >>> [(r.name, r.person, len(r.log.acc)) for r in recs], recs[1].sample_labels[-1]
    ([('hapt-00', 1, 60), ('hapt-01', 2, 40)], 'Walking,Straight,Flat')
    >>> len(read_hapt(path, people={2}))
    1
    """
    path = Path(path)
    try:
        d = np.load(path)
        acc, gyro, label = d["acc"], d["gyro"], d["label"]
        user, start, rate = d["user"], d["start"], float(d["rate_hz"])
    except (OSError, KeyError, ValueError) as e:
        raise SensorLogError(f"{path}: not a HAPT-layout .npz file ({e})") from e
    if len(start) != len(user) + 1:
        raise SensorLogError(f"{path}: 'start' must have one more entry than 'user'")
    out = []
    for i, person in enumerate(user.tolist()):
        if people is not None and person not in people:
            continue
        a, b = int(start[i]), int(start[i + 1])
        t = np.arange(b - a) / rate
        log = SensorLog(
            Stream(t, acc[a:b].astype(np.float64) * GRAVITY),
            Stream(t, gyro[a:b].astype(np.float64)),
            meta={"source": "hapt", "person": str(person), "recording": str(i)},
        )
        out.append(Recording(log, hapt_to_motion(label[a:b]), int(person), f"hapt-{i:02d}"))
    return out


_ILC_TYPES = {
    "TYPE_ACCELEROMETER": ("acc", 3),
    "TYPE_GYROSCOPE": ("gyro", 3),
    "TYPE_MAGNETIC_FIELD": ("mag", 3),
    "TYPE_ROTATION_VECTOR": ("rotvec", 3),
    "TYPE_WAYPOINT": ("waypoint", 2),
}


def _dedupe(t: np.ndarray, v: np.ndarray) -> Stream:
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    return Stream(t[keep], v[keep])


def read_ilc_trace(path: str | Path) -> SensorLog:
    """One mall trace (``.txt`` or ``.txt.gz``) as a log with ``rotvec``/``waypoint`` extras.

    Parameters
    ----------
    path : str or pathlib.Path
        Tab-separated lines ``time_ms<TAB>TYPE_...<TAB>values``; ``#`` lines carry metadata.

    Returns
    -------
    SensorLog
        Streams with times in seconds from the first accelerometer sample.

    Examples
    --------
    >>> import tempfile
    >>> site = Path(tempfile.mkdtemp())
    >>> (site / "traces").mkdir()
    >>> _ = (site / "traces" / "t1.txt").write_text(
    ...     "1000\\tTYPE_ACCELEROMETER\\t0\\t0\\t9.8\\n"
    ...     "1020\\tTYPE_ACCELEROMETER\\t0\\t0\\t9.8\\n"
    ...     "1010\\tTYPE_WAYPOINT\\t1.5\\t2.0\\n")
    >>> log = read_ilc_trace(site / "traces" / "t1.txt")
    >>> len(log.acc), log.extras["waypoint"].t.round(3).tolist()
    (2, [0.01])
    """
    path = Path(path)
    opener = gzip.open if path.suffix == ".gz" else open
    rows: dict[str, tuple[list[float], list[list[float]]]] = {}
    meta: dict[str, str] = {"source": "ilc", "file": path.name}
    with opener(path, "rt", encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.startswith("#"):
                for kv in line[1:].split("\t"):
                    if ":" in kv:
                        k, v = kv.split(":", 1)
                        if k.strip() in ("Model", "FloorName", "SiteID"):
                            meta[k.strip()] = v.strip()
                continue
            parts = line.rstrip("\n").split("\t")
            if len(parts) < 3 or parts[1] not in _ILC_TYPES:
                continue
            name, n_vals = _ILC_TYPES[parts[1]]
            try:
                t = float(parts[0]) / 1000.0
                vals = [float(x) for x in parts[2 : 2 + n_vals]]  # rotvec: x y z (then accuracy)
            except ValueError:
                continue
            if name == "rotvec" and len(vals) == 3:
                vals.append(np.sqrt(max(0.0, 1 - sum(x * x for x in vals))))
            ts, vs = rows.setdefault(name, ([], []))
            ts.append(t)
            vs.append(vals)
    if "acc" not in rows:
        raise SensorLogError(f"{path}: no TYPE_ACCELEROMETER lines")
    t0 = min(rows["acc"][0])
    streams = {n: _dedupe(np.array(ts) - t0, np.array(vs)) for n, (ts, vs) in rows.items()}
    extras: dict[str, Stream] = {k: streams[k] for k in ("rotvec", "waypoint") if k in streams}
    return SensorLog(streams["acc"], streams.get("gyro"), streams.get("mag"), None, extras, meta)


def ilc_trace_files(site_dir: str | Path) -> list[Path]:
    """All ``*/traces/*.txt.gz`` (or the ``*.txt.gz`` of one folder) under ``site_dir``.

    Parameters
    ----------
    site_dir : str or pathlib.Path
        A site folder (floors with ``traces`` folders), a floor folder or a traces folder.

    Returns
    -------
    list of pathlib.Path
        The trace files, sorted.

    Examples
    --------
    >>> import tempfile
    >>> site = Path(tempfile.mkdtemp())
    >>> (site / "traces").mkdir()
    >>> _ = (site / "traces" / "t1.txt").write_text(
    ...     "1000\\tTYPE_ACCELEROMETER\\t0\\t0\\t9.8\\n"
    ...     "1020\\tTYPE_ACCELEROMETER\\t0\\t0\\t9.8\\n"
    ...     "1010\\tTYPE_WAYPOINT\\t1.5\\t2.0\\n")
    >>> [f.name for f in ilc_trace_files(site)]
    ['t1.txt']
    """
    site_dir = Path(site_dir)
    files = sorted(site_dir.glob("*/traces/*.txt*")) or sorted(site_dir.glob("traces/*.txt*"))
    return files or sorted(site_dir.glob("*.txt*"))


def iter_ilc(
    site_dir: str | Path, skipped: list[tuple[Path, str]] | None = None
) -> Iterator[tuple[Path, SensorLog]]:
    """Readable traces under ``site_dir``; unreadable ones (e.g. empty files) are skipped
    and, if ``skipped`` is given, appended to it with the reason.

    Parameters
    ----------
    site_dir : str or pathlib.Path
        Folder searched by :func:`ilc_trace_files`.
    skipped : list, optional
        Receives ``(path, reason)`` of each unreadable trace.

    Yields
    ------
    tuple of (pathlib.Path, SensorLog)
        Each readable trace and its log.

    Examples
    --------
    >>> import tempfile
    >>> site = Path(tempfile.mkdtemp())
    >>> (site / "traces").mkdir()
    >>> _ = (site / "traces" / "t1.txt").write_text(
    ...     "1000\\tTYPE_ACCELEROMETER\\t0\\t0\\t9.8\\n"
    ...     "1020\\tTYPE_ACCELEROMETER\\t0\\t0\\t9.8\\n"
    ...     "1010\\tTYPE_WAYPOINT\\t1.5\\t2.0\\n")
    >>> _ = (site / "traces" / "t0.txt").write_text("")  # empty: skipped
    >>> skipped = []
    >>> [f.name for f, _ in iter_ilc(site, skipped)], [f.name for f, _ in skipped]
    (['t1.txt'], ['t0.txt'])
    """
    for f in ilc_trace_files(site_dir):
        try:
            yield f, read_ilc_trace(f)
        except (SensorLogError, OSError, EOFError) as e:
            if skipped is not None:
                skipped.append((f, str(e)))
